#include "eto/model/hypothesis_head.h"

#include <ATen/Parallel.h>

#include "eto/model/grid.h"
#include "eto/model/hypothesis_geometry.h"
#include "eto/model/layers.h"
#include "eto/util/check.h"
#include "eto/util/vector_clones.h"

namespace eto::model {

namespace {

// One source cell's group-wise correlation with its window: out[g K + k] = mean over group g's
// channels c of f[c] (t[c] + e[k, c]), t the target cell of offset k (none outside the
// target grid: e alone).
ETO_VECTOR_CLONES void CorrelateWindow(const float* f, const float* const* targets,
                                       const float* embed, int64_t K, int64_t groups,
                                       int64_t per_group, float* out) {
  const float scale = 1.f / static_cast<float>(per_group);
  for (int64_t k = 0; k < K; ++k) {
    const float* t = targets[k];
    const float* e = embed + k * groups * per_group;
    for (int64_t g = 0; g < groups; ++g) {
      float sum = 0.f;
      const int64_t c0 = g * per_group;
      if (t) {
#pragma omp simd reduction(+ : sum)
        for (int64_t c = c0; c < c0 + per_group; ++c) sum += f[c] * (t[c] + e[c]);
      } else {
#pragma omp simd reduction(+ : sum)
        for (int64_t c = c0; c < c0 + per_group; ++c) sum += f[c] * e[c];
      }
      out[g * K + k] = sum * scale;
    }
  }
}

}  // namespace

torch::Tensor WindowCorrelation(const torch::Tensor& m1_0, const torch::Tensor& m1_1,
                                const torch::Tensor& best, const torch::Tensor& offset_embed,
                                std::array<int64_t, 2> grid1, int window, int groups) {
  const int64_t B = m1_0.size(0), N0 = m1_0.size(1), N1 = m1_1.size(1), d = m1_0.size(2);
  const int64_t K = static_cast<int64_t>(window) * window, r = window / 2;
  const int64_t h1 = grid1[0], w1 = grid1[1];
  ETO_CHECK(d % groups == 0 && offset_embed.size(0) == K && offset_embed.size(1) == d,
            "window correlation: {} channels, {} groups, embedding [{}, {}]", d, groups,
            offset_embed.size(0), offset_embed.size(1));
  const auto f = m1_0.contiguous(), t = m1_1.contiguous(), e = offset_embed.contiguous();
  const auto cells = best.to(torch::kLong).contiguous();
  auto out = torch::empty({B, N0, groups * K}, m1_0.options());
  const float* fp = f.data_ptr<float>();
  const float* tp = t.data_ptr<float>();
  const float* ep = e.data_ptr<float>();
  const int64_t* bp = cells.data_ptr<int64_t>();
  float* op = out.data_ptr<float>();
  at::parallel_for(0, B * N0, 16, [&](int64_t begin, int64_t end) {
    std::vector<const float*> targets(K);
    for (int64_t m = begin; m < end; ++m) {
      const int64_t b = m / N0, row = bp[m] / w1, col = bp[m] % w1;
      for (int64_t k = 0; k < K; ++k) {
        const int64_t y = row + k / window - r, x = col + k % window - r;
        const bool inside = y >= 0 && y < h1 && x >= 0 && x < w1;
        targets[k] = inside ? tp + (b * N1 + y * w1 + x) * d : nullptr;
      }
      CorrelateWindow(fp + m * d, targets.data(), ep, K, groups, d / groups, op + m * groups * K);
    }
  });
  return out;
}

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

// The window correlation in tensor operations (training, autograd, other devices).
torch::Tensor HypothesisHeadImpl::WindowCorrelationOfTensors(const torch::Tensor& m1_0,
                                                             const torch::Tensor& m1_1,
                                                             const torch::Tensor& best,
                                                             std::array<int64_t, 2> grid1) {
  const int64_t B = m1_0.size(0), N0 = m1_0.size(1), d = m1_0.size(2);
  const int64_t w1 = grid1[1], h1 = grid1[0], r = window_ / 2, K = window_ * window_;
  const auto opts_long = best.options();
  const auto d_range = torch::arange(-r, r + 1, opts_long);
  const auto dy = d_range.repeat_interleave(window_), dx = d_range.repeat(window_);  // [K]
  const auto rows = torch::div(best, w1, "floor").unsqueeze(-1) + dy,
             cols = (best % w1).unsqueeze(-1) + dx;
  const auto inside = (rows >= 0) & (rows < h1) & (cols >= 0) & (cols < w1);  // [B, N0, K]
  const auto index = (rows.clamp(0, h1 - 1) * w1 + cols.clamp(0, w1 - 1)).view({B, N0 * K});
  auto window =
      torch::gather(m1_1, 1, index.unsqueeze(-1).expand({B, N0 * K, d})).view({B, N0, K, d});
  window = window * inside.unsqueeze(-1).to(window.scalar_type()) + offset_embed_;
  return GroupwiseCorrelation(m1_0, window, groups_).flatten(2);  // [B, N0, G*K]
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

  // Group-wise correlation with the window_ x window_ target neighbourhood of a_i* -> target
  // position (within +-2 cells of a_i*) and confidence.
  const int64_t w1 = grid1[1], h1 = grid1[0];
  FlopCount::Add(2.0 * B * N0 * window_ * window_ * d);
  const auto corr =
      FusedCpuPathApplies({m1_0, m1_1, offset_embed_})
          ? WindowCorrelation(m1_0, m1_1, h.best, offset_embed_, grid1, window_, groups_)
          : WindowCorrelationOfTensors(m1_0, m1_1, h.best, grid1);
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
