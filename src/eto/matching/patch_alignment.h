// Sub-pixel alignment of matches by image patches (ours, beyond the paper).
//
// The network's last stage (the uni-directional refinement at 1/2, a soft-argmax over a 7x7
// window of 2-px cells) places a target to ~1 px: matching an image with itself leaves a
// median error of ~0.7 px. Patch alignment moves each target the rest of the way: the patch
// of image 1 around keypoints1, sampled through the match's local linear map from image 0
// (the Jacobian of its homography hypothesis), is aligned to the patch of image 0 around
// keypoints0 by Gauss-Newton on the zero-normalised cross-correlation (ZNCC), i.e.
// Lucas-Kanade on the translation (optionally also the linear map) with gain and bias
// normalised away, in the inverse-compositional form (the linearisation on image 0's patch,
// computed once per match). A match keeps its input
// position when the alignment does not raise the ZNCC, moves it more than max_shift_px, or
// sits on a patch without texture.
#pragma once

#include <opencv2/core.hpp>

#include <vector>

#include "eto/matching/matches.h"

namespace eto {

// Defaults chosen on held-apart validation pairs (`eto validate --set align.*=...`;
// docs/EXPERIMENTS.md), never on evaluation pairs: the 6-parameter fit over a 25x25 patch
// sampled every 2 pixels.
struct PatchAlignmentOptions {
  int radius = 12;      // patches span [-radius, radius]^2 pixels around each point
  int sample_step = 2;  // ... sampled every sample_step pixels ((2 radius / step + 1)^2 samples)
  int iterations = 10;  // Gauss-Newton steps per match, at most
  double converged_px = 1e-3;  // a step moving the target less than this ends the iterations
  double max_shift_px = 6.0;   // a target moved further keeps its input position
  double blur_sigma = 1.0;     // Gaussian pre-smoothing of both images (0: none)
  // Minimum smallest eigenvalue of the patch's normalised gradient matrix: flat or
  // one-dimensional patches (edges) do not constrain both directions and keep their input.
  double min_texture = 0.002;
  // Minimum standard deviation of a patch's intensities (in [0, 1]): flatter patches (walls,
  // sky, where noise and compression would be aligned) keep their input.
  double min_contrast = 0.002;
  // Matches whose patches correlate less than this (ZNCC in [-1, 1], after alignment; image
  // 0's patch not flat) are dropped as wrong; -1 drops none.
  double min_zncc = 0.3;
  // Matches whose target alignment left where it was (no texture, no gain in correlation,
  // moved too far, near the border) stay with the network's target (true), or are dropped
  // (false: the fast preset and batch matching, where the precision of the matches left
  // counts more than the ones dropped; docs/EXPERIMENTS.md).
  bool keep_unaligned = true;
  // Sample image 1's patch through each match's Jacobian (false: the identity for all).
  bool affine = true;
  // Estimate the local linear map too (Gauss-Newton on 6 parameters, starting at the
  // Jacobian), instead of the translation alone: for patches the hypothesis' map distorts
  // (foreshortening, parallax, a wrong hypothesis). The map's entries are damped by
  // affine_damping (Levenberg: their diagonal times 1 + damping); a match whose map moves
  // more than max_affine_change (largest entry change) keeps its input position.
  bool estimate_affine = true;
  double affine_damping = 0.1;
  double max_affine_change = 0.5;
  void Check() const;
};

// What AlignPatches did.
struct PatchAlignmentStats {
  int moved = 0;    // targets moved
  int kept = 0;     // targets left where they were (no gain, too far, no texture, border)
  int dropped = 0;  // matches removed (min_zncc, keep_unaligned), of the moved and kept ones
  double mean_shift_px = 0;  // mean |move| of the moved ones
};

// image0, image1: the images the matches' coordinates refer to (8-bit or float, 1 or 3
// channels; converted to gray). jacobians[i]: d(x1)/d(x0) at match i (empty: the identity
// for every match). Moves matches.keypoints1 in place (keypoints0 stay) and removes the
// matches min_zncc and keep_unaligned drop.
PatchAlignmentStats AlignPatches(const cv::Mat& image0, const cv::Mat& image1,
                                 const std::vector<cv::Matx22f>& jacobians, Matches& matches,
                                 const PatchAlignmentOptions& options = {});

}  // namespace eto
