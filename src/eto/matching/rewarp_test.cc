// The rewarp: its distortion measure and plan say what they claim, a warped view maps pixels
// where its map says, and a matcher matching a strongly zoomed, turned and tilted pair a
// second time finds more and more precise matches (and leaves a nearly translated pair
// alone).
#include "eto/matching/rewarp.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>

#include "eto/matching/matcher.h"
#include "eto/geometry/homography.h"
#include "eto/matching/factory.h"
#include "eto/util/runtime.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"

namespace eto {
namespace {

// x1 = s R(deg) (x0 - c) + c + t, then a tilt along x.
cv::Matx33d Similarity(double s, double deg, const cv::Size& size, double tilt = 0,
                       cv::Point2d t = {0, 0}) {
  const double a = deg * CV_PI / 180, cx = (size.width - 1) / 2.0, cy = (size.height - 1) / 2.0;
  const cv::Matx33d to_centre(1, 0, -cx, 0, 1, -cy, 0, 0, 1);
  const cv::Matx33d back(1, 0, cx + t.x, 0, 1, cy + t.y, 0, 0, 1);
  const cv::Matx33d S(s * std::cos(a), s * std::sin(a), 0, -s * std::sin(a), s * std::cos(a), 0,
                      tilt, 0, 1);
  return back * S * to_centre;
}

// A grid of exact correspondences under H (those landing in image 1).
void Correspondences(const cv::Matx33d& H, const cv::Size& size0, const cv::Size& size1,
                     std::vector<cv::Point2f>& p0, std::vector<cv::Point2f>& p1) {
  p0.clear();
  p1.clear();
  for (int y = 8; y < size0.height; y += 16)
    for (int x = 8; x < size0.width; x += 16) {
      const cv::Point2d q = ApplyHomography(H, cv::Point2d(x, y));
      if (q.x < 0 || q.y < 0 || q.x > size1.width - 1 || q.y > size1.height - 1) continue;
      p0.emplace_back(x, y);
      p1.emplace_back(q);
    }
}

TEST(HomographyDistortion, MeasuresTheBendAwayFromATranslation) {
  const cv::Size size(400, 300);
  EXPECT_NEAR(HomographyDistortion(cv::Matx33d(1, 0, 30, 0, 1, -12, 0, 0, 1), size), 0, 1e-12);
  EXPECT_NEAR(HomographyDistortion(Similarity(1.25, 0, size), size), 0.125, 1e-3);
  EXPECT_NEAR(HomographyDistortion(Similarity(1, 10, size), size), std::sin(5 * CV_PI / 180), 1e-3);
}

TEST(PlanRewarp, FindsTheHomographyAndRefusesWhatItCannotTrust) {
  const cv::Size size(400, 300);
  RewarpOptions o;
  std::vector<cv::Point2f> p0, p1;
  const cv::Matx33d out = Similarity(0.5, 30, size);  // image 1 zoomed out and turned
  Correspondences(out, size, size, p0, p1);
  const auto plan = PlanRewarp(p0, p1, size, o);
  ASSERT_TRUE(plan);
  EXPECT_LT(MeanCornerError(plan->H, out, size), 1e-3);
  EXPECT_EQ(plan->inliers, static_cast<int>(p0.size()));
  const auto inverse = PlanRewarp(p1, p0, size, o);  // the same pair swapped: a zoom-in
  ASSERT_TRUE(inverse);
  EXPECT_LT(MeanCornerError(inverse->H, out.inv(), size), 1e-3);

  Correspondences(Similarity(1.02, 1, size, 0, {20, 5}), size, size, p0, p1);
  EXPECT_FALSE(PlanRewarp(p0, p1, size, o)) << "a near translation is left alone";
  o.min_distortion = 0;
  EXPECT_TRUE(PlanRewarp(p0, p1, size, o)) << "unless asked";

  const cv::Matx33d mirror(-1, 0, size.width - 1, 0, 1, 0, 0, 0, 1);
  Correspondences(mirror * Similarity(0.7, 20, size), size, size, p0, p1);
  EXPECT_FALSE(PlanRewarp(p0, p1, size, o)) << "a mirror folds the image";
  Correspondences(Similarity(0.1, 0, size), size, size, p0, p1);
  EXPECT_FALSE(PlanRewarp(p0, p1, size, o)) << "100x less area";
  Correspondences(out, size, size, p0, p1);
  p0.resize(10);
  p1.resize(10);
  EXPECT_FALSE(PlanRewarp(p0, p1, size, o)) << "too few to trust";

  o.min_inliers = 4;
  EXPECT_THROW(o.Check(), InvalidInput);
  o = RewarpOptions{};
  o.compare_px = 0;
  EXPECT_THROW(o.Check(), InvalidInput);
  o = RewarpOptions{};
  o.planar_share = 1.5;
  EXPECT_THROW(o.Check(), InvalidInput);
}

TEST(WarpView, PutsEachPixelWhereItsMapSays) {
  // A smooth image, so that resampling changes values little.
  cv::Mat image(240, 320, CV_8U);
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x)
      image.at<uchar>(y, x) = cv::saturate_cast<uchar>(128 + 60 * std::sin(x / 23.0) +
                                                       50 * std::cos(y / 17.0 + x / 41.0));
  const cv::Size canvas(300, 260);
  for (const cv::Matx33d& to_view :
       {Similarity(0.4, 35, image.size(), 2e-4, {-10, 15}), Similarity(1.3, -20, image.size())}) {
    const ImageView v = WarpView(image, to_view, canvas);
    ASSERT_EQ(v.image.size(), canvas);
    EXPECT_LT(cv::norm(v.from_image - to_view), 1e-12);
    int checked = 0;
    for (int y = 30; y < image.rows - 30; y += 7)
      for (int x = 30; x < image.cols - 30; x += 7) {
        const cv::Point2d q = ApplyHomography(to_view, cv::Point2d(x, y));
        const int qx = static_cast<int>(std::lround(q.x)), qy = static_cast<int>(std::lround(q.y));
        if (qx < 2 || qy < 2 || qx >= canvas.width - 2 || qy >= canvas.height - 2) continue;
        // The view at the nearest pixel of q against the image where that pixel maps back.
        const cv::Point2d back = ApplyHomography(to_view.inv(), cv::Point2d(qx, qy));
        cv::Mat sample;
        cv::getRectSubPix(image, {1, 1}, cv::Point2f(back), sample);
        EXPECT_NEAR(v.image.at<uchar>(qy, qx), sample.at<uchar>(0, 0), 8) << x << "," << y;
        ++checked;
      }
    EXPECT_GT(checked, 100);
    // Nothing of the image maps to the canvas corner farthest from it: black there.
    const cv::Point2d c = ApplyHomography(to_view.inv(), cv::Point2d(canvas.width - 1, 0));
    if (c.x > image.cols + 2 || c.y < -2) EXPECT_EQ(v.image.at<uchar>(0, canvas.width - 1), 0);
  }
  EXPECT_THROW(WarpView(cv::Mat(), cv::Matx33d::eye(), canvas), InvalidInput);
}

struct Quality {
  size_t matches = 0;
  double within_1px = 0;  // share of matches within 1 px of the truth
  double corner_error = -1;
};

Quality Measure(const Matches& m, const cv::Matx33d& H, const cv::Size& size) {
  Quality q;
  q.matches = m.size();
  if (m.empty()) return q;
  int good = 0;
  for (double e : TransferErrors(H, m.keypoints0, m.keypoints1)) good += e < 1.0;
  q.within_1px = static_cast<double>(good) / m.size();
  if (const auto fit = EstimateHomography(m.keypoints0, m.keypoints1, HomographyOptions{}))
    q.corner_error = MeanCornerError(fit->H, H, size);
  return q;
}

// Image 1 shows image 0 zoomed out 2.2x, turned 40 degrees and tilted: beyond the shipped
// model's training ranges. The rewarp makes the matches precise; on either path (Match or
// Extract + MatchFeatures) alike; a pair it would not bend it leaves exactly as it was.
TEST(Rewarp, MakesAStronglyDeformedPairPrecise) {
  const cv::Size size(480, 360);
  const cv::Mat a = testing::MakeTexturedImage(size, 5);
  const cv::Matx33d H = Similarity(1 / 2.2, 40, size, 3e-4, {12, -8});
  const cv::Mat b = testing::WarpImage(a, H, size);
  MatcherOptions o;  // eto rewarps by default; the view search is another stage
  o.view_search.use = StageUse::kOff;
  const auto matcher = CreateMatcher(o);
  MatcherOptions once_options = o;
  once_options.rewarp.use = StageUse::kOff;
  const auto plain = CreateMatcher(once_options);
  const Quality once = Measure(plain->Match(a, b), H, size);
  const Matches m = matcher->Match(a, b);
  const Quality twice = Measure(m, H, size);
  EXPECT_GT(twice.matches, 100u);
  EXPECT_GT(twice.within_1px, 0.5);
  EXPECT_GT(twice.within_1px, once.within_1px + 0.1);
  ASSERT_GE(twice.corner_error, 0);
  EXPECT_LT(twice.corner_error, 1.0);

  // In two steps: the pair's extracts give Match() exactly at one thread count (oneDNN splits
  // a kernel's work by the threads there are, which changes the rounding, and the matcher
  // follows the machine's load: the count is held here); each image extracted alone, the same
  // up to float rounding (the network batches a pair).
  SetThreadAdaptation(false);
  const Matches fixed = matcher->Match(a, b);
  const auto pair = matcher->ExtractPair(a, b);
  const Matches two_step = matcher->MatchFeatures(*pair[0], *pair[1]);
  SetThreadAdaptation(true);
  EXPECT_EQ(two_step.keypoints0, fixed.keypoints0);
  EXPECT_EQ(two_step.keypoints1, fixed.keypoints1);
  const Matches alone = matcher->MatchFeatures(*matcher->Extract(a), *matcher->Extract(b));
  size_t shared = 0;  // matches of `m` from the same point of image 0 (to 0.01 px)
  double worst_px = 0;
  for (size_t i = 0; i < alone.size(); ++i)
    for (size_t j = 0; j < m.size(); ++j) {
      if (cv::norm(alone.keypoints0[i] - m.keypoints0[j]) > 0.01) continue;
      ++shared;
      worst_px = std::max(worst_px, cv::norm(alone.keypoints1[i] - m.keypoints1[j]));
      break;
    }
  EXPECT_GE(shared, 0.99 * static_cast<double>(m.size()));
  EXPECT_LE(alone.size(), m.size() + m.size() / 100);
  EXPECT_LT(worst_px, 0.01);

  // The classical baselines match once under auto, twice only when asked.
  MatcherOptions sift = o;
  sift.method = "sift";
  const Matches sift_auto = CreateMatcher(sift)->Match(a, b);
  sift.rewarp.use = StageUse::kOff;
  const Matches sift_once = CreateMatcher(sift)->Match(a, b);
  sift.rewarp.use = StageUse::kOn;
  const Matches sift_twice = CreateMatcher(sift)->Match(a, b);
  EXPECT_EQ(sift_auto.keypoints1, sift_once.keypoints1);
  EXPECT_NE(sift_twice.keypoints1, sift_once.keypoints1);

  const cv::Mat c = testing::WarpImage(a, cv::Matx33d(1, 0, 6, 0, 1, -4, 0, 0, 1), size);
  const Matches rewarped = matcher->Match(a, c), one = plain->Match(a, c);
  EXPECT_EQ(rewarped.keypoints0, one.keypoints0);
  EXPECT_EQ(rewarped.keypoints1, one.keypoints1);
}

}  // namespace
}  // namespace eto
