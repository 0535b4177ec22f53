#include "eto/matching/classical_matcher.h"

#include <gtest/gtest.h>

#include "eto/geometry/homography.h"
#include "eto/matching/factory.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"

namespace eto {
namespace {

// A moderate viewpoint change: rotation, scale and perspective.
const cv::Matx33d kWarp(0.85, -0.2, 90.0, 0.15, 0.9, 20.0, 1.5e-4, -1e-4, 1.0);

struct Solved {
  size_t matches = 0;
  double corner_error = 1e9;
};

Solved Solve(const std::string& method, const cv::Mat& a, const cv::Mat& b, const cv::Matx33d& H,
             double threshold_px, ResizeOptions resize = {}) {
  MatcherOptions o;
  o.method = method;
  o.resize = resize;
  const Matches m = CreateMatcher(o)->Match(a, b);
  Solved s;
  s.matches = m.size();
  HomographyOptions ho;
  ho.threshold_px = threshold_px;
  if (const auto fit = EstimateHomography(m.keypoints0, m.keypoints1, ho))
    s.corner_error = MeanCornerError(fit->H, H, a.size());
  return s;
}

TEST(ClassicalMatcher, SiftRecoversGeneratedWarpWithinOnePixel) {
  const cv::Mat a = testing::MakeTexturedImage({640, 480}, 11);
  const cv::Mat b = testing::WarpImage(a, kWarp, {640, 480});
  const Solved s = Solve("sift", a, b, kWarp, 1.0);
  EXPECT_GT(s.matches, 300u);
  EXPECT_LT(s.corner_error, 1.0);
}

TEST(ClassicalMatcher, OrbAndAkazeRecoverGeneratedWarp) {
  const cv::Mat a = testing::MakeTexturedImage({640, 480}, 12);
  const cv::Mat b = testing::WarpImage(a, kWarp, {640, 480});
  for (const char* method : {"orb", "akaze"}) {
    const Solved s = Solve(method, a, b, kWarp, 2.0);
    EXPECT_GT(s.matches, 100u) << method;
    EXPECT_LT(s.corner_error, 3.0) << method;
  }
}

TEST(ClassicalMatcher, KeypointsComeBackInOriginalPixelsWhenResizing) {
  // Matching at half resolution must still give matches in full-resolution pixels.
  const cv::Mat a = testing::MakeTexturedImage({1280, 960}, 13);
  const cv::Matx33d H(1.0, 0.05, 40.0, -0.04, 1.0, 25.0, 0.0, 0.0, 1.0);
  const cv::Mat b = testing::WarpImage(a, H, {1280, 960});
  const Solved s = Solve("sift", a, b, H, 2.0, ResizeOptions::Parse("640"));
  EXPECT_GT(s.matches, 200u);
  EXPECT_LT(s.corner_error, 2.0);
}

TEST(ClassicalMatcher, SolvesOpenCvGrafPair) {
  const auto graf = testing::OpenCvGrafPair();
  ASSERT_TRUE(graf) << "opencv-doc is missing: run scripts/setup.sh";
  // A strong viewpoint change: fit with a tight 1-px threshold, judge at 3 px (HPatches).
  const Solved s = Solve("sift", graf->image0, graf->image1, graf->H, 1.0);
  EXPECT_GT(s.matches, 300u);
  EXPECT_LT(s.corner_error, 3.0);
}

TEST(ClassicalMatcher, TexturelessAndBadInputs) {
  MatcherOptions o;
  o.method = "sift";
  auto sift = CreateMatcher(o);
  const cv::Mat flat(200, 200, CV_8U, cv::Scalar(128));
  EXPECT_EQ(sift->Match(flat, flat).size(), 0u);
  EXPECT_THROW(sift->Match(cv::Mat(), flat), InvalidInput);
  o.method = "superglue";
  try {
    CreateMatcher(o);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("sift"), std::string::npos) << e.what();
  }
  o.method = "sift";
  o.ratio = 1.5f;
  EXPECT_THROW(CreateMatcher(o), InvalidInput);
}

// Images 1 px wide or tall (or of any size too small for a detector's border): no matches
// from every method, no OpenCV assertion.
TEST(ClassicalMatcher, DegenerateSizesGiveNoMatches) {
  const cv::Mat big = testing::MakeTexturedImage({320, 240}, 5);
  for (const char* method : {"sift", "orb", "akaze"}) {
    MatcherOptions o;
    o.method = method;
    auto m = CreateMatcher(o);
    for (const cv::Size s :
         {cv::Size(1, 240), cv::Size(320, 1), cv::Size(1, 1), cv::Size(12, 900)}) {
      const cv::Mat thin =
          big(cv::Rect(0, 0, std::min(s.width, 320), std::min(s.height, 240))).clone();
      EXPECT_EQ(m->Match(thin, big).size(), 0u) << method << " " << s;
      EXPECT_EQ(m->Match(big, thin).size(), 0u) << method << " " << s;
    }
  }
}

}  // namespace
}  // namespace eto
