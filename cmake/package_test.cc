// The installed package: `cmake --install` into a scratch prefix, then the example in
// examples/ configured with find_package(eto), built and run against it.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "eto/testing/cli_run.h"
#include "eto/testing/scratch.h"

namespace eto {
namespace {

TEST(Package, ExampleBuildsAgainstTheInstalledPackage) {
  const std::string dir = testing::ScratchDir();
  const std::string prefix = dir + "/prefix";
  auto r = testing::RunShell(fmt::format("cmake --install {} --prefix {}", ETO_BUILD_DIR, prefix));
  ASSERT_EQ(r.status, 0) << r.output;
  r = testing::RunShell(
      fmt::format("cmake -S {0}/examples -B {1}/build -G Ninja -DCMAKE_BUILD_TYPE=Release "
                  "-DCMAKE_PREFIX_PATH={2} && cmake --build {1}/build",
                  ETO_SOURCE_DIR, dir, prefix));
  ASSERT_EQ(r.status, 0) << r.output;
  const cv::Mat a = testing::MakeTexturedImage({320, 240}, 21);
  cv::imwrite(dir + "/a.png", a);
  const cv::Matx33d H(1, 0.05, 8, -0.04, 1, 5, 0, 0, 1);
  cv::imwrite(dir + "/b.png", testing::WarpImage(a, H, {320, 240}));
  r = testing::RunShell(fmt::format("{0}/build/match_two_images {0}/a.png {0}/b.png sift", dir));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("homography with"), std::string::npos) << r.output;
  // The installed CLI runs too, and errors keep their exit status.
  r = testing::RunShell(fmt::format("{0}/bin/eto methods", prefix));
  EXPECT_EQ(r.status, 0) << r.output;
  r = testing::RunShell(fmt::format("{0}/build/match_two_images {0}/missing.png {0}/b.png", dir));
  EXPECT_EQ(r.status, 2) << r.output;
#ifdef ETO_WITH_PYTHON
  // The installed Python package imports from the prefix and uses the installed model.
  r = testing::RunShell(fmt::format(
      "cd {0} && PYTHONPATH=$(echo {1}/lib/python3*/site-packages) {2} -c \"import eto; "
      "print(eto.__file__); print(eto.default_model_path()); "
      "print(len(eto.Matcher(preset='fast').match('{0}/a.png', '{0}/b.png')))\"",
      dir, prefix, ETO_PYTHON));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find(prefix + "/lib/python3"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(prefix + "/share/eto/"), std::string::npos) << r.output;
#endif
}

}  // namespace
}  // namespace eto
