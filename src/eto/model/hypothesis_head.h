// Hypothesis estimation (paper Sec. 3.3): for every 1/32 source cell, the best target cell,
// a refined target position with a confidence, and a local homography.
#pragma once

#include <torch/torch.h>

#include <array>

#include "eto/model/config.h"
#include "eto/model/hypothesis_geometry.h"
#include "eto/model/layers.h"

namespace eto::model {

struct Hypotheses {
  torch::Tensor logits;   // [B, N0, N1] similarity / sqrt(d), invalid targets at -inf
  torch::Tensor best;     // [B, N0] index of the most similar target cell (long)
  torch::Tensor c_s;      // [B, N0, 2] source cell centres (pixels)
  torch::Tensor p_t;      // [B, N0, 2] predicted target positions (pixels)
  torch::Tensor conf;     // [B, N0] confidence c_i in (0, 1)
  HypothesisShape shape;  // [B, N0] scale, rotation; [B, N0, 4] q
  torch::Tensor H;        // [B, N0, 3, 3] local homographies (translations without homography)
};

class HypothesisHeadImpl : public torch::nn::Module {
 public:
  explicit HypothesisHeadImpl(const EtoConfig& config);
  // m1_0 [B, N0, d] on grid0 (h, w), m1_1 [B, N1, d] on grid1; valid1 [B, N1] optional.
  Hypotheses forward(const torch::Tensor& m1_0, const torch::Tensor& m1_1,
                     std::array<int64_t, 2> grid0, std::array<int64_t, 2> grid1,
                     const torch::Tensor& valid1);

 private:
  torch::Tensor WindowCorrelationOfTensors(const torch::Tensor& m1_0, const torch::Tensor& m1_1,
                                           const torch::Tensor& best, std::array<int64_t, 2> grid1);

  int groups_, window_;
  bool homography_;
  torch::Tensor offset_embed_;  // [K, d] learned encoding of the window offsets
  Mlp position_mlp_{nullptr};   // 800 -> hidden -> hidden -> 3
  Mlp shape_mlp_{nullptr};      // d -> hidden -> 6
};
TORCH_MODULE(HypothesisHead);

// The hypothesis head's group-wise correlation of each source cell m1_0 [B, N0, d] with the
// window x window target cells around its best cell best [B, N0] (m1_1 [B, N1, d] on grid1,
// the offset embedding [window^2, d] added, a cell outside the grid its embedding alone):
// [B, N0, groups * window^2], as GroupwiseCorrelation of the gathered window computes it, in
// one pass without the window's copy. For FusedCpuPathApplies inputs.
torch::Tensor WindowCorrelation(const torch::Tensor& m1_0, const torch::Tensor& m1_1,
                                const torch::Tensor& best, const torch::Tensor& offset_embed,
                                std::array<int64_t, 2> grid1, int window, int groups);

// Pixel centres of all cells of an h x w grid with `stride`, row-major: [h * w, 2] (x, y).
torch::Tensor GridCentres(int64_t h, int64_t w, int stride, const torch::TensorOptions& options);

}  // namespace eto::model
