#include "eto/matching/rewarp.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>

#include "eto/geometry/homography.h"
#include "eto/util/check.h"

namespace eto {

namespace {

// Largest area change kept: beyond it the warped image is mostly too small to match.
constexpr double kMaxAreaRatio = 64.0;

// A warp shrinking an image below this linear scale first shrinks it with area
// interpolation (bilinear sampling alone would alias).
constexpr double kPreShrinkBelow = 0.75;

}  // namespace

void RewarpOptions::Check() const {
  ETO_REQUIRE(ransac_px > 0, "rewarp: ransac_px must be positive, got {}", ransac_px);
  ETO_REQUIRE(compare_px > 0, "rewarp: compare_px must be positive, got {}", compare_px);
  ETO_REQUIRE(planar_share >= 0 && planar_share <= 1,
              "rewarp: planar_share must be in [0, 1], got {}", planar_share);
  ETO_REQUIRE(min_inliers >= 8, "rewarp: min_inliers must be at least 8, got {}", min_inliers);
  ETO_REQUIRE(min_distortion >= 0, "rewarp: min_distortion must be >= 0, got {}", min_distortion);
}

double HomographyDistortion(const cv::Matx33d& H, const cv::Size& size0) {
  const cv::Point2d centre((size0.width - 1) / 2.0, (size0.height - 1) / 2.0);
  const cv::Point2d shift = ApplyHomography(H, centre) - centre;
  double worst = 0;
  for (const cv::Point2d& c : ImageCorners(size0))
    worst = std::max(worst, cv::norm(ApplyHomography(H, c) - (c + shift)));
  return worst / std::hypot(size0.width, size0.height);
}

std::optional<RewarpPlan> PlanRewarp(const std::vector<cv::Point2f>& points0,
                                     const std::vector<cv::Point2f>& points1, const cv::Size& size0,
                                     const RewarpOptions& options) {
  options.Check();
  ETO_CHECK(points0.size() == points1.size(), "{} vs {} points", points0.size(), points1.size());
  if (static_cast<int>(points0.size()) < options.min_inliers) return std::nullopt;
  HomographyOptions fit_options;
  fit_options.threshold_px = options.ransac_px;
  const std::optional<HomographyFit> fit = EstimateHomography(points0, points1, fit_options);
  if (!fit || fit->num_inliers < options.min_inliers) return std::nullopt;
  const cv::Matx33d& H = fit->H;
  // Image 0's corners must stay in front (positive projective depth) and keep their turning
  // direction: otherwise H folds the image or sends part of it to infinity.
  std::array<cv::Point2d, 4> q;
  const std::array<cv::Point2d, 4> c = ImageCorners(size0);
  for (int i = 0; i < 4; ++i) {
    const cv::Vec3d h = H * cv::Vec3d(c[i].x, c[i].y, 1.0);
    if (!(h[2] > 1e-12)) return std::nullopt;
    q[i] = {h[0] / h[2], h[1] / h[2]};
  }
  double area = 0;
  for (int i = 0; i < 4; ++i) {
    const cv::Point2d a = q[(i + 1) % 4] - q[i], b = q[(i + 2) % 4] - q[(i + 1) % 4];
    if (!(a.cross(b) > 0)) return std::nullopt;  // image corners turn clockwise-positive in y-down
    area += q[i].cross(q[(i + 1) % 4]) / 2;
  }
  const double ratio = area / (static_cast<double>(size0.width - 1) * (size0.height - 1));
  if (!(ratio > 1 / kMaxAreaRatio && ratio < kMaxAreaRatio)) return std::nullopt;
  RewarpPlan plan;
  plan.H = H;
  plan.inliers = fit->num_inliers;
  plan.distortion = HomographyDistortion(H, size0);
  if (plan.distortion < options.min_distortion) return std::nullopt;
  return plan;
}

ImageView WarpView(const cv::Mat& image, const cv::Matx33d& to_view, const cv::Size& canvas) {
  ETO_REQUIRE(!image.empty(), "WarpView: the image is empty");
  ETO_REQUIRE(canvas.width > 0 && canvas.height > 0, "WarpView: the canvas is empty");
  // The warp's linear scale at the image centre (the root of its Jacobian's determinant).
  const cv::Point2d centre((image.cols - 1) / 2.0, (image.rows - 1) / 2.0);
  const cv::Vec3d h = to_view * cv::Vec3d(centre.x, centre.y, 1.0);
  const double w = h[2];
  const cv::Matx22d J((to_view(0, 0) - h[0] / w * to_view(2, 0)) / w,
                      (to_view(0, 1) - h[0] / w * to_view(2, 1)) / w,
                      (to_view(1, 0) - h[1] / w * to_view(2, 0)) / w,
                      (to_view(1, 1) - h[1] / w * to_view(2, 1)) / w);
  const double scale = std::sqrt(std::abs(cv::determinant(J)));
  ImageView source = scale < kPreShrinkBelow ? MakeView(image, std::max(scale, 1e-3), 0)
                                             : ImageView{image, cv::Matx33d::eye()};
  const cv::Matx33d rest = to_view * source.from_image.inv();
  ImageView view;
  cv::warpPerspective(source.image, view.image, cv::Mat(rest), canvas, cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar::all(0));
  view.from_image = to_view;
  return view;
}

}  // namespace eto
