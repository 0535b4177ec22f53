// Homography estimation and homography error measures.
#pragma once

#include <opencv2/core.hpp>

#include <array>
#include <optional>
#include <string>
#include <vector>

namespace eto {

// Robust estimator behind homography and essential-matrix fits.
enum class RobustEstimator {
  kRansac,  // OpenCV's classic RANSAC
  kMagsac,  // OpenCV's USAC_MAGSAC (MAGSAC++)
};

// Parses "ransac" or "magsac"; throws InvalidInput otherwise.
RobustEstimator ParseRobustEstimator(const std::string& name);
std::string ToString(RobustEstimator e);

struct HomographyOptions {
  RobustEstimator estimator = RobustEstimator::kRansac;
  // Maximum reprojection error of an inlier, in pixels.
  double threshold_px = 3.0;
  // Desired confidence of the robust estimator.
  double confidence = 0.9999;
  // Maximum robust iterations.
  int max_iterations = 10000;

  void Check() const;
};

struct HomographyFit {
  cv::Matx33d H;               // maps points of image 0 to image 1, H(2,2) = 1
  std::vector<uchar> inliers;  // one flag per input correspondence
  int num_inliers = 0;
};

// Fits x1 ~ H x0. Returns nullopt with fewer than 4 correspondences or when the estimator
// finds no model.
std::optional<HomographyFit> EstimateHomography(const std::vector<cv::Point2f>& points0,
                                                const std::vector<cv::Point2f>& points1,
                                                const HomographyOptions& options);

// Applies H to a point (x, y) in pixel coordinates.
cv::Point2d ApplyHomography(const cv::Matx33d& H, const cv::Point2d& p);

// H scaled so H(2,2) = 1 (or by its Frobenius norm when H(2,2) is ~0). A homography is
// only defined up to scale; this fixes one representative.
cv::Matx33d NormalizeHomography(const cv::Matx33d& H);

// The centres of an image's corner pixels, around it: (0,0), (w-1,0), (w-1,h-1), (0,h-1).
std::array<cv::Point2d, 4> ImageCorners(const cv::Size& size);

// Mean distance between the four image corners (centres of the corner pixels: (0,0),
// (w-1,0), (w-1,h-1), (0,h-1)) of an image of `size0` warped by H_est and by H_gt, in pixels
// of image 1. This is the HPatches "mean corner error".
double MeanCornerError(const cv::Matx33d& H_est, const cv::Matx33d& H_gt, const cv::Size& size0);

// Distances |H_gt x0 - x1| of each correspondence, in pixels of image 1.
std::vector<double> TransferErrors(const cv::Matx33d& H_gt, const std::vector<cv::Point2f>& points0,
                                   const std::vector<cv::Point2f>& points1);

}  // namespace eto
