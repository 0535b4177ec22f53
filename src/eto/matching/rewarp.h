// Rewarp (ours): a second matching pass on the pair brought nearly into alignment. The
// first pass's matches fit a homography H; image 0 is warped by H into image 1's frame, the
// pair is matched again, and the keypoints of the warped image go back through H^-1. Scale,
// rotation and tilt beyond the network's training ranges (Oxford boat's 2-3x zoom, graf's
// 50-60 degree viewpoint) become a small residual, where the network's targets are precise;
// the first pass only has to be roughly right. Image 0 is the one warped, zoomed in or out,
// because the targets are the precise half of a match: they stay in image 1's own pixels.
// (Warping image 1 instead, whenever H enlarges image 0, magnifies each target's error by
// the zoom on its way back: it lowered the 1-px point accuracy on held-apart validation
// pairs where warping image 0 raised it; docs/EXPERIMENTS.md.)
// The second pass is kept only when a fundamental matrix explains more of its matches than
// of the first pass's (at 1 px when the scene is near-planar, 3 px otherwise), so a scene far
// from one plane keeps its first-pass matches.
#pragma once

#include <opencv2/core.hpp>

#include <optional>
#include <vector>

#include "eto/matching/view_search.h"

namespace eto {

struct RewarpOptions {
  // On by default for eto (docs/EXPERIMENTS.md has the validation figures).
  StageUse use = StageUse::kAuto;
  // RANSAC threshold of the first pass's homography fit, in pixels of the (resized) images.
  double ransac_px = 3.0;
  // RANSAC threshold of the fundamental matrices that compare the two passes (pixels), for
  // pairs whose homography explains at least planar_share of the first pass's matches (a
  // near-planar scene); the others compare at ransac_px. The tight threshold favours a
  // second pass with fewer but more precise matches; on a 3D scene it would favour the one
  // plane the warp flattens, hence the share (docs/EXPERIMENTS.md).
  double compare_px = 1.0;
  double planar_share = 0.5;
  // The homography needs at least this many inliers to be trusted.
  int min_inliers = 20;
  // Only pairs whose homography bends image 0 by at least this much are matched again
  // (HomographyDistortion; 0: every pair): nearly translated pairs (video frames) keep
  // their one pass.
  double min_distortion = 0.1;

  // Throws InvalidInput naming the bad field.
  void Check() const;
};

// How far H is from a translation: the largest distance between a corner of image 0 mapped
// by H and the same corner moved by H's motion of the image centre, over the diagonal of
// image 0. 0 for a translation; a 1.25x zoom gives 0.125, a 10-degree turn 0.087.
double HomographyDistortion(const cv::Matx33d& H, const cv::Size& size0);

// What the second pass does: warp image 0 by the first pass's homography x1 ~ H x0.
struct RewarpPlan {
  cv::Matx33d H;
  int inliers = 0;
  double distortion = 0;
};

// The plan for the first pass's correspondences (points0 in an image of size0), or
// nullopt when there is nothing to gain or nothing to trust: too few homography inliers, a
// homography that folds image 0 or sends part of it to infinity, an area change beyond
// 64x, or a distortion under options.min_distortion.
std::optional<RewarpPlan> PlanRewarp(const std::vector<cv::Point2f>& points0,
                                     const std::vector<cv::Point2f>& points1, const cv::Size& size0,
                                     const RewarpOptions& options);

// `image` warped by `to_view` (a map of its pixels, pixel centres at integers) onto a
// `canvas`-sized view, black where the image does not reach. A shrinking warp first
// shrinks the image with area interpolation (no aliasing), then warps the rest bilinearly.
ImageView WarpView(const cv::Mat& image, const cv::Matx33d& to_view, const cv::Size& canvas);

}  // namespace eto
