// The view search: views map pixels exactly, the options refuse what they cannot do, and a
// matcher searching views recovers a pair turned a quarter and zoomed out.
#include "eto/matching/view_search.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <random>

#include "eto/matching/matcher.h"
#include "eto/geometry/homography.h"
#include "eto/image/image.h"
#include "eto/matching/factory.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"

namespace eto {
namespace {

cv::Point2d Apply(const cv::Matx33d& M, double x, double y) {
  const cv::Vec3d q = M * cv::Vec3d(x, y, 1);
  return {q[0] / q[2], q[1] / q[2]};
}

TEST(MakeView, RotationsMovePixelsWhereTheMapSays) {
  cv::Mat image(7, 11, CV_8U);
  cv::randu(image, 0, 256);
  const cv::Mat before = image.clone();
  for (int rotation : {0, 90, 180, 270, -90}) {
    const ImageView v = MakeView(image, 1.0, rotation);
    ASSERT_EQ(cv::norm(image, before, cv::NORM_INF), 0.0) << "the input changed";
    const bool quarter = rotation == 90 || rotation == 270 || rotation == -90;
    EXPECT_EQ(v.image.cols, quarter ? 7 : 11) << rotation;
    for (int y = 0; y < image.rows; ++y)
      for (int x = 0; x < image.cols; ++x) {
        const cv::Point2d p = Apply(v.from_image, x, y);
        const int px = static_cast<int>(std::lround(p.x)), py = static_cast<int>(std::lround(p.y));
        ASSERT_NEAR(p.x, px, 1e-9);
        ASSERT_EQ(v.image.at<uchar>(py, px), image.at<uchar>(y, x))
            << rotation << " " << x << "," << y;
      }
  }
  // 90 degrees counter-clockwise: the top-right corner goes to the top-left.
  const cv::Point2d corner = Apply(MakeView(image, 1.0, 90).from_image, 10, 0);
  EXPECT_NEAR(corner.x, 0, 1e-9);
  EXPECT_NEAR(corner.y, 0, 1e-9);
}

TEST(MakeView, ScalingFollowsThePixelCentreConventionOfResize) {
  const cv::Mat image = testing::MakeTexturedImage({200, 150}, 3);
  const ImageView v = MakeView(image, 0.5, 0);
  EXPECT_EQ(v.image.size(), cv::Size(100, 75));
  const ResizedImage r = ResizeImage(image, ResizeOptions::Parse("100x75"));
  EXPECT_LT(cv::norm(v.from_image - r.transform.Matrix()), 1e-12);
  EXPECT_EQ(cv::norm(v.image, r.image(cv::Rect({0, 0}, r.valid_size)), cv::NORM_INF), 0.0);
  // Scale, then turn: a point lands where the two maps in that order put it.
  const ImageView both = MakeView(image, 0.5, 270);
  const cv::Point2d p = Apply(both.from_image, 40, 20), s = Apply(r.transform.Matrix(), 40, 20);
  EXPECT_NEAR(p.x, 75 - 1 - s.y, 1e-9);
  EXPECT_NEAR(p.y, s.x, 1e-9);
  // Narrowed: the width alone shrinks more, as a resize to that size does.
  const ImageView narrow = MakeView(image, 1.0, 0, 0.4);
  EXPECT_EQ(narrow.image.size(), cv::Size(80, 150));
  const ResizedImage n = ResizeImage(image, ResizeOptions::Parse("80x150"));
  EXPECT_LT(cv::norm(narrow.from_image - n.transform.Matrix()), 1e-12);
  EXPECT_THROW(MakeView(image, 1.0, 0, 0), InvalidInput);
  EXPECT_THROW(MakeView(image, 1.5, 0), InvalidInput);
  EXPECT_THROW(MakeView(image, 1.0, 45), InvalidInput);
}

// Narrowing along a diagonal: the whole image lands on the canvas, a bright dot goes where the
// map says, the extent along the direction shrinks by the factor and across it is kept.
TEST(MakeView, NarrowingAlongADiagonalMovesPixelsWhereTheMapSays) {
  cv::Mat image(120, 160, CV_8U, cv::Scalar(0));
  cv::circle(image, {40, 30}, 3, cv::Scalar(255), cv::FILLED);
  const ImageView v = MakeView(image, 1.0, 0, 0.25, 45);
  // Corners of the extent map inside the canvas, touching its bounding box.
  double lo_x = 1e9, lo_y = 1e9, hi_x = -1e9, hi_y = -1e9;
  for (double x : {-0.5, 159.5})
    for (double y : {-0.5, 119.5}) {
      const cv::Point2d q = Apply(v.from_image, x, y);
      lo_x = std::min(lo_x, q.x), hi_x = std::max(hi_x, q.x);
      lo_y = std::min(lo_y, q.y), hi_y = std::max(hi_y, q.y);
    }
  EXPECT_NEAR(lo_x, -0.5, 1e-9);
  EXPECT_NEAR(lo_y, -0.5, 1e-9);
  EXPECT_LE(hi_x, v.image.cols - 0.5 + 1e-9);
  EXPECT_LE(hi_y, v.image.rows - 0.5 + 1e-9);
  EXPECT_GT(hi_x, v.image.cols - 1.5);
  // The dot's centre of mass is where the map puts its centre.
  const cv::Moments m = cv::moments(v.image);
  ASSERT_GT(m.m00, 0);
  const cv::Point2d dot = Apply(v.from_image, 40, 30);
  EXPECT_NEAR(m.m10 / m.m00, dot.x, 0.3);
  EXPECT_NEAR(m.m01 / m.m00, dot.y, 0.3);
  // 45 degrees counter-clockwise is (1, -1) / sqrt(2) with y down: lengths along it shrink to
  // a quarter, lengths across it (1, 1) are kept.
  const auto length = [&](cv::Point2d a, cv::Point2d b) {
    return cv::norm(Apply(v.from_image, b.x, b.y) - Apply(v.from_image, a.x, a.y));
  };
  EXPECT_NEAR(length({50, 50}, {60, 40}), 0.25 * std::hypot(10, 10), 1e-9);
  EXPECT_NEAR(length({50, 50}, {60, 60}), std::hypot(10, 10), 1e-9);
  // 90 degrees narrows the height exactly as a resize does.
  const ImageView tall = MakeView(image, 1.0, 0, 0.5, 90);
  EXPECT_EQ(tall.image.size(), cv::Size(160, 60));
  EXPECT_THROW(MakeView(image, 1.0, 0, 0.5, 180), InvalidInput);
}

TEST(ViewSearchOptions, ParsesListsAndRefusesWhatItCannotDo) {
  ViewSearchOptions o;
  EXPECT_TRUE(o.HasViews());  // 1, 0.5 x 0, 90, -90
  o.Check();
  o.scales = {1};
  o.rotations = {0};
  EXPECT_FALSE(o.HasViews());
  EXPECT_EQ(ParseStageUse("off", "view search"), StageUse::kOff);
  EXPECT_THROW(ParseStageUse("yes", "view search"), InvalidInput);
  EXPECT_EQ(ViewSearchOptions::ParseScales("1,0.5,2"), (std::vector<double>{1, 0.5, 2}));
  EXPECT_EQ(ViewSearchOptions::ParseRotations("0,90,-90"), (std::vector<int>{0, 90, -90}));
  EXPECT_THROW(ViewSearchOptions::ParseScales("1,half"), InvalidInput);
  EXPECT_THROW(ViewSearchOptions::ParseRotations(""), InvalidInput);
  EXPECT_EQ(ViewSearchOptions::ParseTilts("1,2.5,0.4"), (std::vector<double>{1, 2.5, 0.4}));
  o.rotations = {0, 45};
  EXPECT_TRUE(o.HasViews());
  EXPECT_THROW(o.Check(), InvalidInput);
  o.rotations = {0};
  o.scales = {1, 0.01};
  EXPECT_THROW(o.Check(), InvalidInput);
  o.scales = {0.5};  // one view, but not the identity
  EXPECT_TRUE(o.HasViews());
  o.Check();
  o.scales = {1};
  o.tilts = {2};
  EXPECT_TRUE(o.HasViews());
  o.tilts = {1, 20};
  EXPECT_THROW(o.Check(), InvalidInput);
  o.tilts = {1, 4};
  EXPECT_EQ(ViewSearchOptions::ParseTiltDirections("0,45,90,135"),
            (std::vector<double>{0, 45, 90, 135}));
  o.tilt_directions = {0, 180};
  EXPECT_THROW(o.Check(), InvalidInput);
  o.tilt_directions = {};
  EXPECT_THROW(o.Check(), InvalidInput);
}

// Image 1 is image 0 turned a quarter and shown at 0.55x: the default matcher (which
// searches rotations and scales) recovers the homography; a pair its first view already
// explains returns exactly what it returns without the search.
TEST(ViewSearch, RecoversAQuarterTurnAndAZoomOut) {
  const cv::Size size(480, 360);
  const cv::Mat a = testing::MakeTexturedImage(size, 8);
  const double s = 0.55, cx = 240, cy = 180;
  // x1 = s R90 (x0 - c) + c, R90: (x, y) -> (y, -x).
  const cv::Matx33d H(0, s, cx - s * cy, -s, 0, cy + s * cx, 0, 0, 1);
  const cv::Mat b = testing::WarpImage(a, H, size);
  const auto matcher = CreateMatcher(MatcherOptions{});
  MatcherOptions one_view;
  one_view.view_search.use = StageUse::kOff;
  const Matches m = matcher->Match(a, b);
  const auto fit = EstimateHomography(m.keypoints0, m.keypoints1, HomographyOptions{});
  ASSERT_TRUE(fit);
  EXPECT_GT(m.size(), 100u);
  EXPECT_LT(MeanCornerError(fit->H, H, size), 3.0);

  const cv::Mat c = testing::WarpImage(a, cv::Matx33d(1, 0, 6, 0, 1, -4, 0, 0, 1), size);
  const Matches searched = matcher->Match(a, c);
  const Matches plain = CreateMatcher(one_view)->Match(a, c);
  EXPECT_EQ(searched.keypoints0, plain.keypoints0);
  EXPECT_EQ(searched.keypoints1, plain.keypoints1);
}

// Image 1 sees image 0's plane from far to the side: foreshortened to 0.2 of its width (and
// tilted a little in depth). Searching tilts (ASIFT's simulated viewpoints) recovers it.
TEST(ViewSearch, RecoversAForeshortenedView) {
  const cv::Size size(480, 360);
  const cv::Mat a = testing::MakeTexturedImage(size, 9);
  const cv::Matx33d H(0.2, 0.02, 190, -0.03, 1.0, 0, 2e-4, 0, 1);
  const cv::Mat b = testing::WarpImage(a, H, size);
  MatcherOptions o;
  o.view_search.tilts = {1, 4};
  const Matches m = CreateMatcher(o)->Match(a, b);
  const auto fit = EstimateHomography(m.keypoints0, m.keypoints1, HomographyOptions{});
  ASSERT_TRUE(fit);
  EXPECT_LT(MeanCornerError(fit->H, H, size), 3.0);
}

// The same foreshortening along a diagonal: image 1 sees image 0's plane squeezed to 0.2
// along (1, -1) / sqrt(2) (a camera moved up and to the side). The tilts along the diagonals
// undo it.
TEST(ViewSearch, RecoversAViewForeshortenedAlongADiagonal) {
  const cv::Size size(480, 360);
  const cv::Mat a = testing::MakeTexturedImage(size, 10);
  const double k = 0.8, ux = std::sqrt(0.5), uy = -std::sqrt(0.5), cx = 240, cy = 180;
  const cv::Matx22d A(1 - k * ux * ux, -k * ux * uy, -k * ux * uy, 1 - k * uy * uy);
  const cv::Vec2d b0 = cv::Vec2d(cx, cy) - A * cv::Vec2d(cx, cy);
  const cv::Matx33d H(A(0, 0), A(0, 1), b0[0], A(1, 0), A(1, 1), b0[1], 1e-4, -1e-4, 1);
  const cv::Mat b = testing::WarpImage(a, H, size);
  MatcherOptions o;
  o.view_search.tilts = {1, 4};
  o.view_search.tilt_directions = {0, 45, 90, 135};
  const Matches m = CreateMatcher(o)->Match(a, b);
  const auto fit = EstimateHomography(m.keypoints0, m.keypoints1, HomographyOptions{});
  ASSERT_TRUE(fit);
  EXPECT_GT(m.size(), 100u);
  EXPECT_LT(MeanCornerError(fit->H, H, size), 3.0);
}

}  // namespace
}  // namespace eto
