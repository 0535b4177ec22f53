// The LoFTR baseline's coarse matching (the base8 variants of the paper's ablation): 1/8
// tokens of both images compared all against all, a dual softmax, and mutual nearest
// neighbours. ETO's own coarse stage (hypotheses at 1/32, segmentation) replaces it.
#pragma once

#include <torch/torch.h>

#include <array>

namespace eto::model {

struct LoftrCoarseMatches {
  torch::Tensor confidence;  // [B, N0, N1] dual-softmax confidence of every cell pair
  torch::Tensor P_s;         // [B, N0, 2] source anchors (1/8 cell centres + offset)
  torch::Tensor P_t;         // [B, N0, 2] each source cell's best target anchor
  torch::Tensor conf;        // [B, N0] its confidence, 0 unless the pair is a mutual best
};

// m0 [B, N0, d], m1 [B, N1, d]: the transformer's tokens on grids grid0, grid1 (rows, cols);
// valid0 [B, N0], valid1 [B, N1]: cells inside the images. Similarities are scaled by
// 1 / (d * temperature) before the two softmaxes.
LoftrCoarseMatches LoftrCoarseMatching(const torch::Tensor& m0, const torch::Tensor& m1,
                                       std::array<int64_t, 2> grid0, std::array<int64_t, 2> grid1,
                                       const torch::Tensor& valid0, const torch::Tensor& valid1,
                                       double temperature);

}  // namespace eto::model
