// Segmentation (paper Sec. 3.4): every 1/8 unit picks, among the hypotheses of the 3x3
// coarse cells around its own (index 4 = its own cell, the paper's H5), the one whose
// region it belongs to, and is mapped by it: P_t = H_pick P_s.
#pragma once

#include <torch/torch.h>

#include <array>

#include "eto/model/config.h"
#include "eto/model/hypothesis_head.h"
#include "eto/model/layers.h"

namespace eto::model {

// Number of candidate hypotheses per unit, and the index of the unit's own cell.
constexpr int kCandidates = 9;
constexpr int kOwnCandidate = 4;

struct Segmented {
  torch::Tensor P_s;         // [B, N2, 2] unit anchors in image 0 (pixels, UnitAnchor)
  torch::Tensor P_t;         // [B, N2, 2] their targets under the picked hypotheses
  torch::Tensor conf;        // [B, N2] confidence of the picked hypothesis
  torch::Tensor pick;        // [B, N2] picked candidate in [0, 9) (long)
  torch::Tensor H;           // [B, N2, 3, 3] the picked hypotheses (image-0 -> image-1 pixels)
  torch::Tensor scores;      // [B, N2, 9] candidate scores (undefined without segmentation)
  torch::Tensor cand_cell;   // [N2, 9] coarse cell index of each candidate (clamped)
  torch::Tensor cand_valid;  // [N2, 9] candidate lies inside the coarse grid
};

// Where each unit's 9 candidate hypotheses map it: [B, N2, 9, 2] pixels of image 1, from a
// Segmented's P_s and cand_cell (the verified scores read image 1 there; L_s and L_H measure
// their errors there).
torch::Tensor CandidateTargets(const Hypotheses& hypotheses, const Segmented& segmented);

class SegmentationImpl : public torch::nn::Module {
 public:
  explicit SegmentationImpl(const EtoConfig& config);
  // m2_0 [B, m2_dim, 4 h0, 4 w0], m1_0 [B, N0, d] on grid0 = (h0, w0); m2_1: image 1's M2
  // (read by seg_verify; undefined falls back to the learned scores). An undefined m2_0
  // skips the scores and takes each unit's own cell (the coarse training stage needs only
  // the candidate geometry).
  Segmented forward(const torch::Tensor& m2_0, const torch::Tensor& m1_0,
                    std::array<int64_t, 2> grid0, const Hypotheses& hypotheses,
                    const torch::Tensor& m2_1 = {});
  void SetVerify(bool verify) { verify_ = verify; }

 private:
  // seg_verify's scores [B, N2, 9]: image 1's M2 at each candidate's target of each unit.
  torch::Tensor VerifiedScores(const torch::Tensor& m2_0, const torch::Tensor& m2_1,
                               const torch::Tensor& targets) const;
  bool enabled_, verify_;
  torch::nn::Linear unit_proj_{nullptr}, cell_proj_{nullptr};
  torch::Tensor sub_embed_;   // [16, m2_dim]: position of the unit inside its cell
  torch::Tensor cand_embed_;  // [9, d]: position of the candidate cell around the unit's
  torch::Tensor log_scale_;   // learned temperature of the cosine scores
};
TORCH_MODULE(Segmentation);

}  // namespace eto::model
