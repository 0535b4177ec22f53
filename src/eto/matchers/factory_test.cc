// The factory's defaults: MatcherOptions{} is the eto method with the model that ships in the
// repository, and that model recovers known homographies (a generated warp; OpenCV's graf
// pair with its true homography).
#include "eto/matchers/factory.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "eto/geometry/homography.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"

namespace eto {
namespace {

// Mean corner error (pixels) of the RANSAC homography of the default matcher's matches, and
// the number of matches.
std::pair<double, size_t> DefaultMatcherCornerError(const cv::Mat& a, const cv::Mat& b,
                                                    const cv::Matx33d& H) {
  const auto matcher = CreateMatcher(MatcherOptions{});
  EXPECT_EQ(matcher->Name(), "eto");
  const Matches m = matcher->Match(a, b);
  const auto fit = EstimateHomography(m.keypoints0, m.keypoints1, HomographyOptions{});
  if (!fit) return {1e9, m.size()};
  return {MeanCornerError(fit->H, H, a.size()), m.size()};
}

TEST(DefaultMatcher, IsTheShippedEtoModel) {
  const MatcherOptions o;
  EXPECT_EQ(o.method, "eto");
  EXPECT_TRUE(o.model_path.empty());
  EXPECT_TRUE(std::filesystem::exists(DefaultModelPath())) << DefaultModelPath();
  // A missing weights file is reported by its path.
  MatcherOptions missing;
  missing.model_path = testing::ScratchDir() + "/none.etow";
  try {
    CreateMatcher(missing);
    ADD_FAILURE() << "no error for a missing weights file";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("none.etow"), std::string::npos) << e.what();
  }
}

TEST(DefaultMatcher, RecoversAGeneratedWarp) {
  const cv::Matx33d H(0.9, -0.12, 60.0, 0.1, 0.95, 20.0, 1e-4, -5e-5, 1.0);
  const cv::Mat a = testing::MakeTexturedImage({640, 480}, 21);
  const cv::Mat b = testing::WarpImage(a, H, {640, 480});
  const auto [error, matches] = DefaultMatcherCornerError(a, b, H);
  EXPECT_GT(matches, 1000u);
  EXPECT_LT(error, 3.0);
}

TEST(DefaultMatcher, SolvesOpenCvGrafPair) {
  const auto graf = testing::OpenCvGrafPair();
  ASSERT_TRUE(graf) << "opencv-doc is missing: run scripts/setup.sh";
  const auto [error, matches] = DefaultMatcherCornerError(graf->image0, graf->image1, graf->H);
  EXPECT_GT(matches, 1000u);
  EXPECT_LT(error, 5.0);
}

}  // namespace
}  // namespace eto
