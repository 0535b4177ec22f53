#include "eto/model/hypothesis_head.h"

#include "eto/model/grid.h"

namespace eto::model {

torch::Tensor GridCentres(int64_t h, int64_t w, int stride, const torch::TensorOptions& options) {
  const double offset = CellCentre(0, stride);
  const auto ys = torch::arange(h, options) * stride + offset;
  const auto xs = torch::arange(w, options) * stride + offset;
  return torch::stack(torch::meshgrid({ys, xs}, "ij"), -1).flip(-1).reshape({h * w, 2});
}

HypothesisHeadImpl::HypothesisHeadImpl(const EtoConfig& c)
    : groups_(c.corr_groups), window_(c.corr_window), homography_(c.homography) {
  const int K = window_ * window_;
  offset_embed_ = register_parameter("offset_embed", torch::randn({K, c.d_model}) * 0.02);
  position_mlp_ = register_module(
      "position_mlp", Mlp(std::vector<int>{groups_ * K, c.head_hidden, c.head_hidden, 3}));
  if (homography_)
    shape_mlp_ = register_module("shape_mlp", Mlp(std::vector<int>{c.d_model, c.head_hidden, 6}));
}

Hypotheses HypothesisHeadImpl::forward(const torch::Tensor& m1_0, const torch::Tensor& m1_1,
                                       std::array<int64_t, 2> grid0, std::array<int64_t, 2> grid1,
                                       const torch::Tensor& valid1) {
  const int64_t B = m1_0.size(0), N0 = m1_0.size(1), N1 = m1_1.size(1), d = m1_0.size(2);
  Hypotheses h;
  // Target cell a_i* = argmax over target cells of <f_i, f_a> / sqrt(d).
  h.logits = torch::matmul(m1_0, m1_1.transpose(1, 2)) / std::sqrt(static_cast<double>(d));
  FlopCount::Add(2.0 * B * N0 * N1 * d);
  if (valid1.defined())
    h.logits = h.logits.masked_fill(~valid1.unsqueeze(1), -std::numeric_limits<float>::infinity());
  h.best = h.logits.argmax(-1);  // [B, N0]

  // The window_ x window_ target neighbourhood of a_i*.
  const int64_t w1 = grid1[1], h1 = grid1[0], r = window_ / 2, K = window_ * window_;
  const auto opts_long = h.best.options();
  const auto d_range = torch::arange(-r, r + 1, opts_long);
  const auto dy = d_range.repeat_interleave(window_), dx = d_range.repeat(window_);  // [K]
  const auto rows = torch::div(h.best, w1, "floor").unsqueeze(-1) + dy,
             cols = (h.best % w1).unsqueeze(-1) + dx;
  const auto inside = (rows >= 0) & (rows < h1) & (cols >= 0) & (cols < w1);  // [B, N0, K]
  const auto index = (rows.clamp(0, h1 - 1) * w1 + cols.clamp(0, w1 - 1)).view({B, N0 * K});
  auto window =
      torch::gather(m1_1, 1, index.unsqueeze(-1).expand({B, N0 * K, d})).view({B, N0, K, d});
  window = window * inside.unsqueeze(-1).to(window.scalar_type()) + offset_embed_;

  // Group-wise correlation -> target position (within +-2 cells of a_i*) and confidence.
  const auto corr = GroupwiseCorrelation(m1_0, window, groups_).flatten(2);  // [B, N0, G*K]
  FlopCount::Add(2.0 * B * N0 * K * d);
  const auto out = position_mlp_(corr);                                      // [B, N0, 3]
  const auto centres1 = GridCentres(h1, w1, kCoarseStride, m1_0.options());  // [N1, 2]
  const auto best_centre = centres1.index_select(0, h.best.flatten()).view({B, N0, 2});
  h.p_t = best_centre + (0.5 * (window_ - 1) * kCoarseStride) * torch::tanh(out.narrow(-1, 0, 2));
  h.conf = torch::sigmoid(out.select(-1, 2));

  // Shape of the local map: scale, rotation, Q; H from the four reference points.
  h.c_s = GridCentres(grid0[0], grid0[1], kCoarseStride, m1_0.options()).expand({B, N0, 2});
  if (homography_) {
    h.shape = DecodeShape(torch::sigmoid(shape_mlp_(m1_0)));
  } else {  // translation only: s = 1, r = 0, Q = 0
    h.shape.scale = torch::ones({B, N0}, m1_0.options());
    h.shape.rotation = torch::zeros({B, N0}, m1_0.options());
    h.shape.q = torch::zeros({B, N0, 4}, m1_0.options());
  }
  h.H = HypothesisHomography(h.c_s, h.p_t, h.shape);
  return h;
}

}  // namespace eto::model
