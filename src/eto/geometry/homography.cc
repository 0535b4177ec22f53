#include "eto/geometry/homography.h"

#include <opencv2/calib3d.hpp>

#include <cmath>

#include "eto/util/check.h"

namespace eto {

RobustEstimator ParseRobustEstimator(const std::string& name) {
  if (name == "ransac") return RobustEstimator::kRansac;
  if (name == "magsac") return RobustEstimator::kMagsac;
  throw InvalidInput(fmt::format("unknown robust estimator '{}'; use 'ransac' or 'magsac'", name));
}

std::string ToString(RobustEstimator e) {
  return e == RobustEstimator::kRansac ? "ransac" : "magsac";
}

void HomographyOptions::Check() const {
  ETO_REQUIRE(threshold_px > 0.0 && std::isfinite(threshold_px),
              "homography threshold must be a positive number of pixels, got {}", threshold_px);
  ETO_REQUIRE(confidence > 0.0 && confidence < 1.0,
              "homography confidence must be in (0, 1), got {}", confidence);
  ETO_REQUIRE(max_iterations >= 1, "homography max_iterations must be >= 1, got {}",
              max_iterations);
}

std::optional<HomographyFit> EstimateHomography(const std::vector<cv::Point2f>& points0,
                                                const std::vector<cv::Point2f>& points1,
                                                const HomographyOptions& options) {
  options.Check();
  ETO_CHECK(points0.size() == points1.size(), "{} vs {} points", points0.size(), points1.size());
  if (points0.size() < 4) return std::nullopt;
  const int method = options.estimator == RobustEstimator::kRansac ? cv::RANSAC : cv::USAC_MAGSAC;
  HomographyFit fit;
  cv::Mat H;
  try {
    H = cv::findHomography(points0, points1, method, options.threshold_px, fit.inliers,
                           options.max_iterations, options.confidence);
  } catch (const cv::Exception&) {
    return std::nullopt;  // degenerate input (e.g. all points collinear)
  }
  if (H.empty()) return std::nullopt;
  H.convertTo(H, CV_64F);
  fit.H = NormalizeHomography(cv::Matx33d(H));
  fit.num_inliers = cv::countNonZero(fit.inliers);
  for (int i = 0; i < 9; ++i)
    if (!std::isfinite(fit.H.val[i])) return std::nullopt;
  return fit;
}

cv::Point2d ApplyHomography(const cv::Matx33d& H, const cv::Point2d& p) {
  const cv::Vec3d q = H * cv::Vec3d(p.x, p.y, 1.0);
  return {q[0] / q[2], q[1] / q[2]};
}

cv::Matx33d NormalizeHomography(const cv::Matx33d& H) {
  const double n = cv::norm(H);
  ETO_CHECK(n > 0.0, "zero homography");
  if (std::abs(H(2, 2)) > 1e-12 * n) return H * (1.0 / H(2, 2));
  return H * (1.0 / n);
}

std::array<cv::Point2d, 4> ImageCorners(const cv::Size& size) {
  const double w = size.width - 1.0, h = size.height - 1.0;
  return {cv::Point2d(0, 0), cv::Point2d(w, 0), cv::Point2d(w, h), cv::Point2d(0, h)};
}

double MeanCornerError(const cv::Matx33d& H_est, const cv::Matx33d& H_gt, const cv::Size& size0) {
  double sum = 0.0;
  for (const auto& c : ImageCorners(size0)) {
    const cv::Point2d d = ApplyHomography(H_est, c) - ApplyHomography(H_gt, c);
    sum += std::hypot(d.x, d.y);
  }
  const double e = sum / 4.0;
  return std::isfinite(e) ? e : std::numeric_limits<double>::infinity();
}

std::vector<double> TransferErrors(const cv::Matx33d& H_gt, const std::vector<cv::Point2f>& points0,
                                   const std::vector<cv::Point2f>& points1) {
  ETO_CHECK(points0.size() == points1.size(), "{} vs {} points", points0.size(), points1.size());
  std::vector<double> errors(points0.size());
  for (size_t i = 0; i < points0.size(); ++i) {
    const cv::Point2d d = ApplyHomography(H_gt, points0[i]) - cv::Point2d(points1[i]);
    errors[i] = std::hypot(d.x, d.y);
  }
  return errors;
}

}  // namespace eto
