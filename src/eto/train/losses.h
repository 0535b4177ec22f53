// The training losses of the paper (Sec. 3.6; docs/ARCHITECTURE.md), from a known homography.
//
//   L_H  coarse: per source cell, a classification loss on the target-cell distribution when
//        the predicted cell is more than theta_1 cells from the true one, otherwise a
//        correspondence loss: for the unit anchors of the cell, the error of the best of the 9
//        neighbouring hypotheses (non-centre errors x2, largest errors trimmed); plus a BCE
//        on the hypothesis confidence c_i (under sparse truth, data::GroundTruth::Complete
//        false, on the cells whose truth is known only).
//   L_s  segmentation: focal loss (gamma 2) on the 9 candidate scores; positive = the
//        candidate with least error if under 3 px, negatives = those over 5 px.
//   L_r  refinement: L2 between the refined and the true target inside the window, and a
//        BCE on the fine confidence (positive: true target in the window and error < 1.6 px).
//        The middle refinement (ours, EtoConfig::mid_window) gets the same L2 inside its
//        own window, with its own weight and scale. Ours, off by default: a cross-entropy
//        of each heat map against the bilinear split of the true target over its window
//        cells (w_refine_heatmap, w_mid_heatmap).
#pragma once

#include <torch/torch.h>

#include <array>
#include <map>
#include <string>

#include "eto/data/ground_truth.h"
#include "eto/model/network.h"

namespace eto::train {

// Which losses a training stage optimises (paper: coarse first, then fine with the coarse
// part frozen; end-to-end is offered too).
enum class Stage { kCoarse, kFine, kEndToEnd };
Stage ParseStage(const std::string& name);
std::string ToString(Stage s);

struct LossOptions {
  // Weights (the authors' code: classify 100, position 1.5, no-match 20, seg 5,
  // refine-position 100, refine-confidence 10).
  double w_classify = 100.0, w_position = 1.5, w_confidence = 20.0;
  double w_segmentation = 5.0;
  double w_refine_position = 100.0, w_refine_confidence = 10.0;
  double w_mid_position = 100.0;  // ours: the middle refinement's L2
  // Ours: cross-entropy of each refinement's heat map against the bilinear split of the
  // true target (model::WindowTargetDistribution); 0 = off (the paper).
  double w_refine_heatmap = 0.0, w_mid_heatmap = 0.0;
  // theta_1, in cells (Chebyshev distance between predicted and true target cell).
  int theta1_cells = 1;
  // Position errors are divided by these before squaring / weighting (pixels).
  double position_scale_px = 8.0, refine_scale_px = 2.0, mid_scale_px = 8.0;
  // Fraction of the largest correspondence errors dropped (outlier trimming).
  double trim = 0.1;
  double seg_positive_px = 3.0, seg_negative_px = 5.0, focal_gamma = 2.0;
  double fine_positive_px = 1.6;
  // Under sparse truth (data::GroundTruth::Complete() false: real posed scenes), whether the
  // confidence terms (the hypothesis confidence c_i, the refinement's confidence) train on its
  // known cells. Sparse truth knows only where points were triangulated: nothing marks the
  // cells that have no match (occluded, out of view), so its labels are nearly all positive.
  // false leaves the confidences to the complete-truth batches.
  bool sparse_confidence = true;
  void Check() const;
};

struct LossTerms {
  torch::Tensor total;                    // scalar to minimise
  std::map<std::string, double> parts;    // each weighted term, for logs
  std::map<std::string, double> metrics;  // accuracies and errors, for logs
};

// `split` [B, N, K]: the bilinear split of the true targets over a refinement's window cells,
// model::WindowTargetDistribution(gt - r.centre, r.offsets, r.stride); `weights`: the
// refinement's heat maps (Refined::weights). Both meaningful where the truth is inside the
// window.
// The heat-map term, [B, N]: the cross-entropy of the heat maps against the split.
torch::Tensor HeatmapCrossEntropy(const torch::Tensor& weights, const torch::Tensor& split);
// The heat maps' mass on the (up to four) cells of the split, [B, N], no gradient: 1 when a
// heat map is one mode at the truth.
torch::Tensor HeatMassAtTruth(const torch::Tensor& weights, const torch::Tensor& split);

// `gt` maps image-0 pixels to image-1 pixels (a homography, or depth + pose); `size` is
// the (h, w) of image 1.
LossTerms ComputeLosses(const model::NetworkOutput& out, const data::GroundTruth& gt,
                        std::array<int64_t, 2> size, const model::EtoConfig& config, Stage stage,
                        const LossOptions& options);

}  // namespace eto::train
