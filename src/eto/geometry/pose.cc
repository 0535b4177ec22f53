#include "eto/geometry/pose.h"

#include <opencv2/calib3d.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

#include "eto/util/check.h"

namespace eto {

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

std::vector<cv::Point2d> Normalise(const std::vector<cv::Point2f>& points, const cv::Matx33d& K) {
  std::vector<cv::Point2d> out(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    out[i] = {(points[i].x - K(0, 2)) / K(0, 0), (points[i].y - K(1, 2)) / K(1, 1)};
  }
  return out;
}

}  // namespace

void PoseOptions::Check() const {
  ETO_REQUIRE(threshold_px > 0.0 && std::isfinite(threshold_px),
              "pose threshold must be a positive number of pixels, got {}", threshold_px);
  ETO_REQUIRE(confidence > 0.0 && confidence < 1.0, "pose confidence must be in (0, 1), got {}",
              confidence);
  ETO_REQUIRE(max_iterations >= 1, "pose max_iterations must be >= 1, got {}", max_iterations);
}

std::optional<RelativePose> EstimateRelativePose(const std::vector<cv::Point2f>& points0,
                                                 const std::vector<cv::Point2f>& points1,
                                                 const cv::Matx33d& K0, const cv::Matx33d& K1,
                                                 const PoseOptions& options) {
  options.Check();
  ETO_CHECK(points0.size() == points1.size(), "{} vs {} points", points0.size(), points1.size());
  if (points0.size() < 5) return std::nullopt;
  const double focal = (K0(0, 0) + K0(1, 1) + K1(0, 0) + K1(1, 1)) / 4.0;
  ETO_REQUIRE(focal > 0.0 && std::isfinite(focal), "intrinsics have a non-positive focal length");
  const std::vector<cv::Point2d> n0 = Normalise(points0, K0), n1 = Normalise(points1, K1);
  const double threshold = options.threshold_px / focal;
  const int method = options.estimator == RobustEstimator::kRansac ? cv::RANSAC : cv::USAC_MAGSAC;

  cv::Mat E, mask;
  try {
    E = cv::findEssentialMat(n0, n1, cv::Mat::eye(3, 3, CV_64F), method, options.confidence,
                             threshold, options.max_iterations, mask);
  } catch (const cv::Exception&) {
    return std::nullopt;
  }
  if (E.empty() || E.cols != 3 || E.rows % 3 != 0) return std::nullopt;

  // findEssentialMat may return several solutions stacked; keep the one with most
  // points passing the cheirality test.
  std::optional<RelativePose> best;
  for (int k = 0; k < E.rows / 3; ++k) {
    cv::Mat R, t, m = mask.clone();
    int n = 0;
    try {
      n = cv::recoverPose(E.rowRange(3 * k, 3 * k + 3), n0, n1, cv::Mat::eye(3, 3, CV_64F), R, t,
                          1e9, m);
    } catch (const cv::Exception&) {
      continue;
    }
    if (!best || n > best->num_inliers) {
      RelativePose p;
      R.convertTo(R, CV_64F);
      t.convertTo(t, CV_64F);
      p.R = cv::Matx33d(R);
      p.t = cv::Vec3d(t.at<double>(0), t.at<double>(1), t.at<double>(2));
      p.inliers.assign(m.begin<uchar>(), m.end<uchar>());
      for (auto& f : p.inliers) f = f ? 1 : 0;
      p.num_inliers = n;
      best = std::move(p);
    }
  }
  return best;
}

double RotationErrorDeg(const cv::Matx33d& R_gt, const cv::Matx33d& R_est) {
  const cv::Matx33d D = R_gt.t() * R_est;
  const double c = std::clamp((cv::trace(D) - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * kRadToDeg;
}

double TranslationErrorDeg(const cv::Vec3d& t_gt, const cv::Vec3d& t_est) {
  const double ng = cv::norm(t_gt), ne = cv::norm(t_est);
  if (ng < 1e-12) return 0.0;
  if (ne < 1e-12) return 90.0;
  const double c = std::clamp(t_gt.dot(t_est) / (ng * ne), -1.0, 1.0);
  const double e = std::acos(c) * kRadToDeg;
  return std::min(e, 180.0 - e);
}

std::vector<double> EpipolarErrors(const std::vector<cv::Point2f>& points0,
                                   const std::vector<cv::Point2f>& points1, const cv::Matx33d& K0,
                                   const cv::Matx33d& K1, const cv::Matx33d& R,
                                   const cv::Vec3d& t) {
  ETO_REQUIRE(points0.size() == points1.size(),
              "epipolar errors need as many points in image 0 as in image 1 ({} vs {})",
              points0.size(), points1.size());
  ETO_REQUIRE(cv::norm(t) > 1e-12, "epipolar errors need a non-zero translation");
  const cv::Matx33d tx(0, -t[2], t[1], t[2], 0, -t[0], -t[1], t[0], 0);
  const cv::Matx33d F = K1.inv().t() * tx * R * K0.inv();
  std::vector<double> errors;
  errors.reserve(points0.size());
  for (size_t i = 0; i < points0.size(); ++i) {
    const cv::Vec3d x0(points0[i].x, points0[i].y, 1), x1(points1[i].x, points1[i].y, 1);
    const cv::Vec3d l1 = F * x0, l0 = F.t() * x1;  // lines in image 1 and image 0
    const double n1 = std::hypot(l1[0], l1[1]), n0 = std::hypot(l0[0], l0[1]);
    const double r = std::abs(x1.dot(l1));
    errors.push_back(n0 > 0 && n1 > 0 ? 0.5 * (r / n1 + r / n0)
                                      : std::numeric_limits<double>::infinity());
  }
  return errors;
}

cv::Matx44d CameraToCamera(const cv::Matx44d& cam0_to_world, const cv::Matx44d& cam1_to_world) {
  return cam1_to_world.inv() * cam0_to_world;
}

double PoseErrorDeg(const cv::Matx33d& R_gt, const cv::Vec3d& t_gt, const cv::Matx33d& R_est,
                    const cv::Vec3d& t_est) {
  return std::max(RotationErrorDeg(R_gt, R_est), TranslationErrorDeg(t_gt, t_est));
}

}  // namespace eto
