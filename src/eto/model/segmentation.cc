#include "eto/model/segmentation.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "eto/model/grid.h"
#include "eto/model/layers.h"
#include "eto/util/runtime.h"
#include "eto/util/vector_clones.h"

namespace eto::model {

namespace {
constexpr int kUnitsPerCell = kCoarseStride / kMiddleStride;  // 4 units of 1/8 per 1/32 side

// One unit's scores against its K candidate targets: out[k] = scale a . b_k / |b_k|, b_k the
// bilinear sample of image 1's rows (h x w cells of C, zeros outside) at f[k].
ETO_VECTOR_CLONES void VerifiedScoresOfUnit(const float* am, const float* rows, const float* f,
                                            int64_t K, int64_t C, int64_t h, int64_t w, float scale,
                                            float* sampled, float* out) {
  for (int64_t k = 0; k < K; ++k) {
    const float fx = f[2 * k], fy = f[2 * k + 1];
    const float x0 = std::floor(fx), y0 = std::floor(fy);
    const float wx = fx - x0, wy = fy - y0;
    std::fill(sampled, sampled + C, 0.f);
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx) {
        const int64_t xi = static_cast<int64_t>(x0) + dx, yi = static_cast<int64_t>(y0) + dy;
        if (xi < 0 || xi >= w || yi < 0 || yi >= h) continue;  // zeros outside
        const float weight = (dx ? wx : 1 - wx) * (dy ? wy : 1 - wy);
        const float* r = rows + (yi * w + xi) * C;
#pragma omp simd
        for (int64_t c = 0; c < C; ++c) sampled[c] += r[c] * weight;
      }
    float dot = 0, norm2 = 0;
#pragma omp simd reduction(+ : dot, norm2)
    for (int64_t c = 0; c < C; ++c) {
      dot += am[c] * sampled[c];
      norm2 += sampled[c] * sampled[c];
    }
    out[k] = dot / std::max(std::sqrt(norm2), 1e-12f) * scale;
  }
}

// VerifiedScores without autograd (inference on the CPU, fp32): each candidate's bilinear
// read, its norm and its dot product with the unit's normalised feature in one pass over the
// four rows it reads, instead of four [B, N2, 9, C] gathers and products. The same arithmetic,
// the sums in another order.
//   a [B * N2, C]: image 0's normalised M2 per unit; rows [B * h * w, C]: image 1's M2;
//   f [B * N2, 9, 2]: the targets in image 1's M2 cells (clamped, finite).
torch::Tensor FusedVerifiedScores(const torch::Tensor& a, const torch::Tensor& rows,
                                  const torch::Tensor& f, int64_t N2, int64_t h, int64_t w,
                                  float scale) {
  const int64_t M = a.size(0), C = a.size(1), K = f.size(1);
  auto out = torch::empty({M, K}, a.options());
  const float *ap = a.data_ptr<float>(), *rp = rows.data_ptr<float>(), *fp = f.data_ptr<float>();
  float* op = out.data_ptr<float>();
  ParallelChunks(M, 64, [&](int64_t begin, int64_t end) {
    std::vector<float> sampled(C);
    for (int64_t m = begin; m < end; ++m)
      VerifiedScoresOfUnit(ap + m * C, rp + m / N2 * h * w * C, fp + m * K * 2, K, C, h, w, scale,
                           sampled.data(), op + m * K);
  });
  return out;
}

}  // namespace

SegmentationImpl::SegmentationImpl(const EtoConfig& c)
    : enabled_(c.segmentation), verify_(c.seg_verify) {
  if (!enabled_) return;
  unit_proj_ = register_module("unit_proj", torch::nn::Linear(c.m2_dim, c.seg_dim));
  cell_proj_ = register_module("cell_proj", torch::nn::Linear(c.d_model, c.seg_dim));
  sub_embed_ = register_parameter("sub_embed",
                                  torch::randn({kUnitsPerCell * kUnitsPerCell, c.m2_dim}) * 0.02);
  cand_embed_ = register_parameter("cand_embed", torch::randn({kCandidates, c.d_model}) * 0.02);
  log_scale_ = register_parameter("log_scale", torch::full({1}, std::log(10.0)));
}

torch::Tensor CandidateTargets(const Hypotheses& hyp, const Segmented& s) {
  const int64_t B = hyp.H.size(0), N2 = s.P_s.size(1);
  const auto H =
      torch::gather(hyp.H, 1,
                    s.cand_cell.reshape({1, -1, 1, 1}).expand({B, N2 * kCandidates, 3, 3}))
          .view({B, N2, kCandidates, 3, 3});
  return geometry::ApplyHomographies(H, s.P_s.unsqueeze(2).unsqueeze(3)).squeeze(3);
}

torch::Tensor SegmentationImpl::VerifiedScores(const torch::Tensor& m2_0, const torch::Tensor& m2_1,
                                               const torch::Tensor& targets) const {
  namespace F = torch::nn::functional;
  const int64_t B = targets.size(0), N2 = targets.size(1);
  // Bilinear read of image 1's M2 at the targets, zero outside (grid_sample's zeros padding,
  // align_corners false: cell i's centre is pixel 8i + 3.5), as four row gathers from a
  // [B * h * w, C] map, each reading C contiguous channels (grid_sample on the [B, C, h, w]
  // map strides through them, several times slower on the CPU; the network test pins the two
  // to each other).
  const int64_t C = m2_1.size(1), h = m2_1.size(2), w = m2_1.size(3);
  const auto rows = m2_1.permute({0, 2, 3, 1}).reshape({B * h * w, C});
  // Non-finite targets (a degenerate hypothesis) and far-away ones read zeros.
  const auto f =
      ((targets.nan_to_num(-1e6, -1e6, -1e6) - (kMiddleStride / 2.0 - 0.5)) / kMiddleStride)
          .clamp(-2, std::max(h, w) + 1);
  const auto norm = F::NormalizeFuncOptions().dim(-1);
  const auto a = F::normalize(m2_0.flatten(2).transpose(1, 2), norm);  // [B, N2, C]
  if (FusedCpuPathApplies({rows, f}))
    return FusedVerifiedScores(a.reshape({B * N2, C}).contiguous(), rows.contiguous(),
                               f.reshape({B * N2, kCandidates, 2}).contiguous(), N2, h, w,
                               log_scale_.exp().item<float>())
        .view({B, N2, kCandidates});
  const auto fx = f.select(-1, 0), fy = f.select(-1, 1);  // [B, N2, 9]
  const auto x0 = fx.floor(), y0 = fy.floor();
  const auto wx = fx - x0, wy = fy - y0;
  const auto base = (torch::arange(B, fx.options().dtype(torch::kLong)) * (h * w)).view({B, 1, 1});
  torch::Tensor sampled;
  for (int dy = 0; dy < 2; ++dy) {
    for (int dx = 0; dx < 2; ++dx) {
      const auto xi = (x0 + dx).to(torch::kLong), yi = (y0 + dy).to(torch::kLong);
      const auto inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h);
      const auto weight = ((dx ? wx : 1 - wx) * (dy ? wy : 1 - wy) * inside.to(fx.scalar_type()));
      const auto index = base + yi.clamp(0, h - 1) * w + xi.clamp(0, w - 1);
      const auto term = rows.index_select(0, index.flatten()).view({B, N2, kCandidates, C}) *
                        weight.unsqueeze(-1).to(rows.scalar_type());
      sampled = sampled.defined() ? sampled + term : term;
    }
  }
  const auto b = F::normalize(sampled, norm);              // [B, N2, 9, C]
  return (a.unsqueeze(2) * b).sum(-1) * log_scale_.exp();  // [B, N2, 9]
}

Segmented SegmentationImpl::forward(const torch::Tensor& m2_0, const torch::Tensor& m1_0,
                                    std::array<int64_t, 2> grid0, const Hypotheses& hyp,
                                    const torch::Tensor& m2_1) {
  const int64_t h0 = grid0[0], w0 = grid0[1];
  const int64_t B = m1_0.size(0), h2 = h0 * kUnitsPerCell, w2 = w0 * kUnitsPerCell, N2 = h2 * w2;
  const auto lopt = torch::TensorOptions().dtype(torch::kLong).device(m1_0.device());
  Segmented s;
  s.P_s = (GridCentres(h2, w2, kMiddleStride, m1_0.options()) + kAnchorOffset).expand({B, N2, 2});

  // Candidate cells: the 3x3 coarse cells around each unit's own cell.
  const auto r8 = torch::arange(h2, lopt).repeat_interleave(w2);
  const auto c8 = torch::arange(w2, lopt).repeat(h2);
  const auto d = torch::arange(-1, 2, lopt);
  const auto dy = d.repeat_interleave(3), dx = d.repeat(3);                   // [9]
  const auto cr = torch::div(r8, kUnitsPerCell, "floor").unsqueeze(-1) + dy;  // [N2, 9]
  const auto cc = torch::div(c8, kUnitsPerCell, "floor").unsqueeze(-1) + dx;
  s.cand_valid = (cr >= 0) & (cr < h0) & (cc >= 0) & (cc < w0);
  s.cand_cell = cr.clamp(0, h0 - 1) * w0 + cc.clamp(0, w0 - 1);

  if (enabled_ && m2_0.defined() && verify_ && m2_1.defined()) {
    s.scores = VerifiedScores(m2_0, m2_1, CandidateTargets(hyp, s));
    s.scores =
        s.scores.masked_fill(~s.cand_valid.unsqueeze(0), -std::numeric_limits<float>::infinity());
    s.pick = s.scores.argmax(-1);
  } else if (enabled_ && m2_0.defined()) {
    // Score = cosine(proj(f2_j + pos(sub-position)), proj(f1_n + pos(n))) * learned scale.
    const auto sub = (r8 % kUnitsPerCell) * kUnitsPerCell + (c8 % kUnitsPerCell);       // [N2]
    const auto f2 = m2_0.flatten(2).transpose(1, 2) + sub_embed_.index_select(0, sub);  // [B,N2,C2]
    const auto a = torch::nn::functional::normalize(
        CountedLinear(unit_proj_, f2), torch::nn::functional::NormalizeFuncOptions().dim(-1));
    const auto cells = CountedLinear(cell_proj_, m1_0);  // [B,N0,S]
    // proj(f1_n + pos(n)) = proj(f1_n) + W pos(n): project the embedding without the bias.
    const auto cand = cells.index_select(1, s.cand_cell.flatten()).view({B, N2, kCandidates, -1}) +
                      torch::matmul(cand_embed_, cell_proj_->weight.t());
    const auto b = torch::nn::functional::normalize(
        cand, torch::nn::functional::NormalizeFuncOptions().dim(-1));
    s.scores = (a.unsqueeze(2) * b).sum(-1) * log_scale_.exp();  // [B,N2,9]
    s.scores =
        s.scores.masked_fill(~s.cand_valid.unsqueeze(0), -std::numeric_limits<float>::infinity());
    s.pick = s.scores.argmax(-1);
  } else {
    s.pick = torch::full({B, N2}, kOwnCandidate, lopt);
  }

  const auto picked_cell = torch::gather(s.cand_cell.unsqueeze(0).expand({B, N2, kCandidates}), 2,
                                         s.pick.unsqueeze(-1))
                               .squeeze(-1);  // [B, N2]
  s.H = torch::gather(hyp.H, 1, picked_cell.view({B, N2, 1, 1}).expand({B, N2, 3, 3}));
  s.P_t = geometry::ApplyHomographies(s.H, s.P_s.unsqueeze(-2)).squeeze(-2);
  s.conf = torch::gather(hyp.conf, 1, picked_cell);
  return s;
}

}  // namespace eto::model
