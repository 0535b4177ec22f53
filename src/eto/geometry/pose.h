// Relative pose from correspondences (essential matrix + cheirality), and pose errors.
#pragma once

#include <opencv2/core.hpp>

#include <optional>
#include <vector>

#include "eto/geometry/homography.h"

namespace eto {

struct PoseOptions {
  RobustEstimator estimator = RobustEstimator::kRansac;
  // Inlier threshold in PIXELS; it is divided by the mean focal length to get the
  // threshold on normalised image coordinates (the LoFTR / SuperGlue protocol).
  double threshold_px = 0.5;
  double confidence = 0.99999;
  int max_iterations = 10000;

  void Check() const;
};

// X1 = R * X0 + t: camera-0 coordinates to camera-1 coordinates.
struct RelativePose {
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d t{0, 0, 0};  // unit length when estimated (scale is unobservable)
  std::vector<uchar> inliers;
  int num_inliers = 0;
};

// Estimates the essential matrix from pixel correspondences and intrinsics K0, K1, then
// the pose with the most points in front of both cameras (OpenCV recoverPose). Returns
// nullopt with fewer than 5 correspondences or when no model is found.
std::optional<RelativePose> EstimateRelativePose(const std::vector<cv::Point2f>& points0,
                                                 const std::vector<cv::Point2f>& points1,
                                                 const cv::Matx33d& K0, const cv::Matx33d& K1,
                                                 const PoseOptions& options);

// Angle of R_gt^T R_est in degrees.
double RotationErrorDeg(const cv::Matx33d& R_gt, const cv::Matx33d& R_est);

// Angle between translation directions in degrees, folded to [0, 90] because the sign of
// an essential-matrix translation is ambiguous. 0 when t_gt is (numerically) zero.
double TranslationErrorDeg(const cv::Vec3d& t_gt, const cv::Vec3d& t_est);

// Symmetric epipolar distance of each correspondence under the pose (R, t) with
// intrinsics K0, K1, in pixels: the mean of the distance of points1[i] to the epipolar line
// F points0[i] (image 1) and of points0[i] to F^T points1[i] (image 0), F = K1^-T [t]x R K0^-1.
// A correspondence whose epipolar line is undefined (at an epipole) gets +inf. Throws
// InvalidInput when the lists differ in length or t is zero (no epipolar geometry).
std::vector<double> EpipolarErrors(const std::vector<cv::Point2f>& points0,
                                   const std::vector<cv::Point2f>& points1, const cv::Matx33d& K0,
                                   const cv::Matx33d& K1, const cv::Matx33d& R, const cv::Vec3d& t);

// The relative pose T_0to1 (X1 = T X0) of two cameras given as camera-to-world poses P0, P1
// (ScanNet's pose files): P1^-1 P0.
cv::Matx44d CameraToCamera(const cv::Matx44d& cam0_to_world, const cv::Matx44d& cam1_to_world);

// max(rotation error, translation error), the pose error of the LoFTR/SuperGlue protocol.
double PoseErrorDeg(const cv::Matx33d& R_gt, const cv::Vec3d& t_gt, const cv::Matx33d& R_est,
                    const cv::Vec3d& t_est);

}  // namespace eto
