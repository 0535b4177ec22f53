#include <gtest/gtest.h>

#include <cstdlib>

#include "eto/util/runtime.h"

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  // Fuzzed image headers may claim huge sizes; OpenCV refuses to allocate more than this
  // many pixels before decoding (its default, 2^30, would make such cases take gigabytes).
  // Tests that need larger images set it for the process they start.
  setenv("OPENCV_IO_MAX_IMAGE_PIXELS", "50000000", 0);
  eto::InitRuntime();
  return RUN_ALL_TESTS();
}
