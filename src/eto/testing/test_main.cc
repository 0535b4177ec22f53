#include <gtest/gtest.h>

#include "eto/util/runtime.h"

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  eto::InitRuntime();
  return RUN_ALL_TESTS();
}
