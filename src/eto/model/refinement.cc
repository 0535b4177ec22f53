#include "eto/model/refinement.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "eto/model/dnnl_kernels.h"
#include "eto/model/grid.h"
#include "eto/util/vector_clones.h"

namespace eto::model {

namespace {

// Features of window cells around `centres` [B, N, 2]: [B, N, K, C].
torch::Tensor SampleWindows(const torch::Tensor& m3, const torch::Tensor& centres,
                            const torch::Tensor& offsets) {
  const int64_t B = centres.size(0), N = centres.size(1), K = offsets.size(0);
  const auto points = (centres.unsqueeze(2) + offsets).view({B, N * K, 2});
  return SampleAtPixels(m3, points, kFineStride).view({B, N, K, m3.size(1)});
}

// Cells of a map f [B, C, h, w] of the lattice's level at window positions around lattice
// points `centres` [B, N, 2]: [B, N, K, C], zeros outside the map. Exact gathers, no
// interpolation: rows of one [B*h*w + 1, C] table whose last row is zero (for cells outside
// the map), so that it is a plain row copy (index_select), not a per-channel gather.
torch::Tensor GatherWindows(const torch::Tensor& f, const Lattice& lattice,
                            const torch::Tensor& centres, const torch::Tensor& offsets) {
  const int64_t B = f.size(0), C = f.size(1), h = f.size(2), w = f.size(3);
  const int64_t N = centres.size(1), K = offsets.size(0);
  const auto cells = lattice.Cells(centres).unsqueeze(2) + lattice.Cells(offsets + lattice.origin);
  const auto cx = cells.select(-1, 0), cy = cells.select(-1, 1);  // [B, N, K]
  const auto inside = (cx >= 0) & (cx < w) & (cy >= 0) & (cy < h);
  const auto batch = torch::arange(B, cells.options()).view({B, 1, 1}) * (h * w);
  const auto index =
      (batch + cy.clamp(0, h - 1) * w + cx.clamp(0, w - 1)).masked_fill(~inside, B * h * w);
  const auto table = torch::cat(
      {f.permute({0, 2, 3, 1}).reshape({B * h * w, C}), torch::zeros({1, C}, f.options())});
  return table.index_select(0, index.flatten()).view({B, N, K, C});
}

// The window attention without autograd (inference on the CPU, fp32), read straight from
// the projected target map: no window copy and no index tensor. Two passes over each match's
// window rows around torch's vectorised softmax: the logits (their window embedding part by
// the same per-match kernel), then the head-mean weights, their soft-argmax (WindowSoftArgmax) and
// the attended message; the same arithmetic as the batched path of UniRefinementImpl::forward.
//   map [B, h, w, C] contiguous: the projected target map W f (channels last)
//   cells [B, N, 2] (x, y): the lattice cell each window is centred on
//   q [B*N, C]: the queries; e [K, C]: the window embedding's part W e_k + b
//   offsets [K, 2]: the window cells' offsets; peak_radius: WindowSoftArgmax's
// Returns weights [B*N, K] (head-mean attention), the soft-argmax shift [B*N, 2] and, with
// `message`, the attended message sum_k attn_kh (g + e)_kh [B*N, C] (heads side by side).
struct Attended {
  torch::Tensor weights, shift, message;
};

class WindowRowReader {
 public:
  WindowRowReader(const torch::Tensor& map, const torch::Tensor& cells, int window, int64_t N)
      : cells_(cells.contiguous()),
        zeros_(map.size(3), 0.0f),
        data_(map.data_ptr<float>()),
        cell_xy_(cells_.data_ptr<int64_t>()),
        h_(map.size(1)),
        w_(map.size(2)),
        C_(map.size(3)),
        window_(window),
        N_(N) {}
  // The rows of match m's window cells, row-major (zeros outside the map), into rows[K].
  void Rows(int64_t m, const float** rows) const {
    const int64_t* c = cell_xy_ + 2 * m;
    const int64_t x0 = c[0] - window_ / 2, y0 = c[1] - window_ / 2;
    const float* image = data_ + m / N_ * h_ * w_ * C_;
    for (int64_t i = 0, y = y0; y < y0 + window_; ++y)
      for (int64_t x = x0; x < x0 + window_; ++x, ++i)
        rows[i] = x < 0 || x >= w_ || y < 0 || y >= h_ ? zeros_.data() : image + (y * w_ + x) * C_;
  }

 private:
  torch::Tensor cells_;
  std::vector<float> zeros_;
  const float* data_;
  const int64_t* cell_xy_;
  int64_t h_, w_, C_;
  int window_;
  int64_t N_;
};

// Eight floats as one value (GCC's vector extension): one AVX register in the AVX2 clone,
// two SSE registers in the baseline one.
typedef float Float8 __attribute__((vector_size(32)));
typedef int Index8 __attribute__((vector_size(32)));  // shuffle masks

// One match's window logits: lm[h K + k] += scale q_h . g_kh over its window's rows g_k.
ETO_VECTOR_CLONES void AddWindowLogits(const float* qm, const float* const* rows, int64_t K,
                                       int64_t H, int64_t D, float scale, float* lm) {
  if (H == 4 && D % 8 == 0) {
    // The shipped networks' heads: each head's products as one vector, then the four heads'
    // lane sums at once by pairwise shuffles (lanes 0-3 of abcd), instead of one horizontal
    // reduction per head.
    const Index8 even = {0, 8, 2, 10, 4, 12, 6, 14}, odd = {1, 9, 3, 11, 5, 13, 7, 15};
    const Index8 low = {0, 1, 8, 9, 4, 5, 12, 13}, high = {2, 3, 10, 11, 6, 7, 14, 15};
    const Index8 halves = {4, 5, 6, 7, 0, 1, 2, 3};
    for (int64_t k = 0; k < K; ++k) {
      const float* row = rows[k];
      Float8 p[4];
      for (int64_t hd = 0; hd < 4; ++hd) {
        p[hd] = Float8{};
        for (int64_t d = hd * D; d < (hd + 1) * D; d += 8) {
          Float8 q8, g8;
          std::memcpy(&q8, qm + d, sizeof q8);
          std::memcpy(&g8, row + d, sizeof g8);
          p[hd] += q8 * g8;
        }
      }
      const Float8 ab = __builtin_shuffle(p[0], p[1], even) + __builtin_shuffle(p[0], p[1], odd);
      const Float8 cd = __builtin_shuffle(p[2], p[3], even) + __builtin_shuffle(p[2], p[3], odd);
      Float8 abcd = __builtin_shuffle(ab, cd, low) + __builtin_shuffle(ab, cd, high);
      abcd += __builtin_shuffle(abcd, halves);
      for (int64_t hd = 0; hd < 4; ++hd) lm[hd * K + k] += abcd[hd] * scale;
    }
    return;
  }
  for (int64_t k = 0; k < K; ++k) {
    const float* row = rows[k];
    for (int64_t hd = 0; hd < H; ++hd) {
      float acc = 0;
#pragma omp simd reduction(+ : acc)
      for (int64_t d = hd * D; d < (hd + 1) * D; ++d) acc += qm[d] * row[d];
      lm[hd * K + k] += acc * scale;
    }
  }
}

// One match's attended message: om += sum_k attn_hk (g_k + e_k), head by head.
ETO_VECTOR_CLONES void AddWindowMessage(const float* attn, const float* const* rows, const float* e,
                                        int64_t K, int64_t H, int64_t D, float* om) {
  const int64_t C = H * D;
  for (int64_t k = 0; k < K; ++k) {
    const float *row = rows[k], *ek = e + k * C;
    for (int64_t hd = 0; hd < H; ++hd) {
      const float w = attn[hd * K + k];
#pragma omp simd
      for (int64_t d = hd * D; d < (hd + 1) * D; ++d) om[d] += w * (row[d] + ek[d]);
    }
  }
}

// A linear layer on the matches' rows: BLAS (torch::linear, the training path's arithmetic),
// which needs nothing compiled for the match count; that count changes with every pair, and
// oneDNN compiles a kernel for each.
torch::Tensor PerMatchLinear(const torch::nn::Linear& layer, const torch::Tensor& x) {
  FlopCount::Add(2.0 * (x.numel() / x.size(-1)) * layer->weight.numel());
  return torch::linear(x, layer->weight, layer->bias);
}

Attended FusedWindowAttention(const torch::Tensor& map, const torch::Tensor& cells, int window,
                              const torch::Tensor& q, const torch::Tensor& e, int64_t H,
                              const torch::Tensor& offsets, int peak_radius, bool message) {
  const int64_t N = cells.size(1), M = map.size(0) * N, C = map.size(3), K = e.size(0), D = C / H;
  const WindowRowReader rows(map, cells, window, N);
  const auto qc = q.contiguous(), ec = e.contiguous(), offsets_c = offsets.contiguous();
  const float *qp = qc.data_ptr<float>(), *ep = ec.data_ptr<float>();
  const float* offp = offsets_c.data_ptr<float>();
  const float scale = 1.0f / std::sqrt(static_cast<float>(D));
  Attended out;
  out.weights = torch::empty({M, K}, q.options());
  out.shift = torch::empty({M, 2}, q.options());
  if (message) out.message = torch::zeros({M, C}, q.options());
  float *wp = out.weights.data_ptr<float>(), *sp = out.shift.data_ptr<float>();
  float* op = message ? out.message.data_ptr<float>() : nullptr;
  // The logits [M, H, K]: each match's window embedding part q_h . e_kh, then its q_h . g_kh
  // from its window's rows, both by the same kernel (a batched BLAS product for the first,
  // with a few thousand matches of 8-wide heads, took longer than both together); then
  // torch's vectorised softmax over the window.
  auto logits = torch::empty({M, H, K}, q.options());
  float* lp = logits.data_ptr<float>();
  std::vector<const float*> e_rows(K);
  for (int64_t k = 0; k < K; ++k) e_rows[k] = ep + k * C;
  at::parallel_for(0, M, 16, [&](int64_t begin, int64_t end) {
    std::vector<const float*> window_rows(K);
    for (int64_t m = begin; m < end; ++m) {
      float* lm = lp + m * H * K;
      std::fill(lm, lm + H * K, 0.0f);
      AddWindowLogits(qp + m * C, e_rows.data(), K, H, D, scale, lm);
      rows.Rows(m, window_rows.data());
      AddWindowLogits(qp + m * C, window_rows.data(), K, H, D, scale, lm);
    }
  });
  const auto attn_all = torch::softmax(logits, -1);
  const float* ap = attn_all.data_ptr<float>();
  at::parallel_for(0, M, 16, [&](int64_t begin, int64_t end) {
    std::vector<const float*> window_rows(K);
    for (int64_t m = begin; m < end; ++m) {
      const float* attn = ap + m * H * K;  // [H, K]
      // The head-mean weights and their peak (the first of equal maxima, as argmax).
      float* wm = wp + m * K;
      int64_t peak = 0;
      for (int64_t k = 0; k < K; ++k) {
        float sum = 0;
        for (int64_t hd = 0; hd < H; ++hd) sum += attn[hd * K + k];
        wm[k] = sum / H;
        if (wm[k] > wm[peak]) peak = k;
      }
      // WindowSoftArgmax: over the cells within peak_radius of the peak (0: the whole window).
      const int64_t reach = peak_radius > 0 ? peak_radius : window;
      const int64_t px = peak % window, py = peak / window;
      float total = 0, sx = 0, sy = 0;
      for (int64_t y = std::max<int64_t>(py - reach, 0);
           y <= std::min<int64_t>(py + reach, window - 1); ++y)
        for (int64_t x = std::max<int64_t>(px - reach, 0);
             x <= std::min<int64_t>(px + reach, window - 1); ++x) {
          const int64_t k = y * window + x;
          total += wm[k];
          sx += wm[k] * offp[2 * k];
          sy += wm[k] * offp[2 * k + 1];
        }
      sp[2 * m] = peak_radius > 0 ? sx / total : sx;
      sp[2 * m + 1] = peak_radius > 0 ? sy / total : sy;
      if (!op) continue;
      rows.Rows(m, window_rows.data());
      AddWindowMessage(attn, window_rows.data(), ep, K, H, D, op + m * C);
    }
  });
  return out;
}

}  // namespace

torch::Tensor Lattice::Cells(const torch::Tensor& xy) const {
  return torch::round((xy - origin) / stride).to(torch::kLong);
}

torch::Tensor Lattice::Snap(const torch::Tensor& xy) const {
  return torch::round((xy - origin) / stride) * stride + origin;
}

torch::Tensor Lattice::WindowOffsets(int window, const torch::TensorOptions& options) const {
  const auto r = (torch::arange(window, options) - window / 2) * stride;
  return torch::stack({r.repeat(window), r.repeat_interleave(window)}, -1);  // (x, y)
}

torch::Tensor SnapToFineCell(const torch::Tensor& xy) { return Lattice::Fine().Snap(xy); }

torch::Tensor WindowSoftArgmax(const torch::Tensor& weights, const torch::Tensor& offsets,
                               int stride, int peak_radius) {
  if (peak_radius <= 0) return torch::matmul(weights, offsets);
  const int64_t K = offsets.size(0);
  const auto peak = offsets.index_select(0, weights.argmax(-1).flatten())
                        .view({weights.size(0), weights.size(1), 1, 2});
  // Offsets are exact multiples of the stride: half a stride of slack is exact.
  const auto near =
      (offsets.view({1, 1, K, 2}) - peak).abs().amax(-1) < (peak_radius + 0.5) * stride;
  const auto w = weights * near.to(weights.scalar_type());
  return torch::matmul(w, offsets) / w.sum(-1, true);  // the peak's own weight is > 0
}

torch::Tensor WindowTargetDistribution(const torch::Tensor& target_offset,
                                       const torch::Tensor& offsets, int stride) {
  const auto d = (target_offset.unsqueeze(-2) - offsets).abs() / double(stride);  // [B, N, K, 2]
  const auto tent = (1.0 - d).clamp_min(0.0);
  return tent.select(-1, 0) * tent.select(-1, 1);
}

UniRefinementImpl::UniRefinementImpl(const EtoConfig& c)
    : UniRefinementImpl(c.m3_dim, c.fine_window, c.fine_heads, Lattice::Fine(), true,
                        c.peak_radius) {}

UniRefinementImpl::UniRefinementImpl(int C, int window, int heads, Lattice lattice, bool confidence,
                                     int peak_radius)
    : window_(window), heads_(heads), peak_radius_(peak_radius), lattice_(lattice) {
  q_ = register_module("q", torch::nn::Linear(C, C));
  kv_ = register_module("kv", torch::nn::Linear(C, C));
  if (confidence) {  // the confidence reads the attended message: merge exists only for it
    merge_ = register_module("merge", torch::nn::Linear(C, C));
    conf_ = register_module("conf", torch::nn::Linear(2 * C, 1));
  }
  window_embed_ = register_parameter("window_embed", torch::randn({window_ * window_, C}) * 0.02);
}

Refined UniRefinementImpl::forward(const torch::Tensor& query, const torch::Tensor& target,
                                   const torch::Tensor& P_t) {
  Refined r;
  const int64_t B = P_t.size(0), N = P_t.size(1);
  r.offsets = lattice_.WindowOffsets(window_, P_t.options());
  r.stride = lattice_.stride;
  r.centre = lattice_.Snap(P_t);
  const int64_t K = r.offsets.size(0), C = target.size(1), H = heads_, D = C / H;
  // kv(f + e_k) = W f + (W e_k + b) = g + e: project the target map once (every window cell
  // is a map cell, since the window is centred on a lattice point) and keep the window
  // embedding's part e [K, C] apart (it is the same for every match).
  const auto e = torch::matmul(window_embed_, kv_->weight.t()) + kv_->bias;  // [K, C]
  const auto q = PerMatchLinear(q_, query).view({B * N, H, D});
  FlopCount::Add(2.0 * target.numel() * C + 4.0 * B * N * K * C);
  if (FusedCpuPathApplies({target, q})) {
    const auto map = (map_dnnl_ ? map_dnnl_->Run(target, 1, 0, false).permute({0, 2, 3, 1})
                                : Linear(target.permute({0, 2, 3, 1}), kv_->weight))
                         .contiguous();
    const Attended a =
        FusedWindowAttention(map, lattice_.Cells(r.centre), window_, q.view({B * N, C}), e, H,
                             r.offsets, SoftArgmaxRadius(*this, peak_radius_), bool(conf_));
    r.weights = a.weights.view({B, N, K});
    r.P_t = r.centre + a.shift.view({B, N, 2});
    if (conf_) {
      const auto message = PerMatchLinear(merge_, a.message.view({B, N, C}));
      r.conf = torch::sigmoid(PerMatchLinear(conf_, torch::cat({query, message}, -1)).squeeze(-1));
    }
    return r;
  }
  // With autograd: gather the windows g, then the per-head logits q_h . (g + e)_h, the g part
  // as one batched product with a block-diagonal [C, H] arrangement of q (no
  // [B, N, H, K, D] copy of the windows), the e part per head.
  const auto projected = torch::conv2d(target, kv_->weight.view({C, C, 1, 1}));  // [B, C, h, w]
  const auto g = GatherWindows(projected, lattice_, r.centre, r.offsets).view({B * N, K, C});
  const auto eye = torch::eye(H, q.options());
  const auto q_blocks = (q.unsqueeze(-1) * eye.view({1, H, 1, H})).view({B * N, C, H});
  const auto e_heads = e.view({K, H, D}).permute({1, 2, 0});  // [H, D, K]
  const auto logits =
      (torch::bmm(g, q_blocks) + torch::matmul(q.transpose(0, 1), e_heads).permute({1, 2, 0})) /
      std::sqrt(double(D));                     // [BN, K, H]
  const auto attn = torch::softmax(logits, 1);  // over K
  r.weights = attn.mean(-1).view({B, N, K});
  r.P_t = r.centre + WindowSoftArgmax(r.weights, r.offsets, lattice_.stride,
                                      SoftArgmaxRadius(*this, peak_radius_));
  if (conf_) {
    // The attended message sum_k attn_kh (g + e)_kh: the diagonal head blocks of attn^T g,
    // plus attn_h^T e_h.
    const auto attn_t = attn.transpose(1, 2);  // [BN, H, K]
    const auto from_g = torch::bmm(attn_t, g)
                            .view({B * N, H, H, D})
                            .diagonal(0, 1, 2)
                            .permute({0, 2, 1});  // [BN, H, D]
    const auto from_e = torch::matmul(attn_t.transpose(0, 1), e.view({K, H, D}).transpose(0, 1))
                            .transpose(0, 1);  // [BN, H, D]
    const auto message = CountedLinear(merge_, (from_g + from_e).reshape({B, N, C}));
    r.conf = torch::sigmoid(CountedLinear(conf_, torch::cat({query, message}, -1)).squeeze(-1));
  }
  return r;
}

void UniRefinementImpl::Fuse() {
  map_dnnl_.reset();
  const auto& w = kv_->weight;
  if (DnnlServes(w))
    map_dnnl_ = std::make_shared<DnnlConv>(w.view({w.size(0), w.size(1), 1, 1}),
                                           torch::zeros({w.size(0)}, w.options()));
}

void UniRefinementImpl::Unfuse() { map_dnnl_.reset(); }

BasicRefinementImpl::BasicRefinementImpl(const EtoConfig& c)
    : window_(c.basic_window), peak_radius_(c.peak_radius) {
  self_ = register_module("self", AttentionLayer(c.m3_dim, c.fine_heads, false));
  cross_ = register_module("cross", AttentionLayer(c.m3_dim, c.fine_heads, false));
  conf_ = register_module("conf", torch::nn::Linear(2 * c.m3_dim, 1));
}

Refined BasicRefinementImpl::forward(const torch::Tensor& m3_0, const torch::Tensor& m3_1,
                                     const torch::Tensor& P_s, const torch::Tensor& P_t) {
  Refined r;
  const int64_t B = P_s.size(0), N = P_s.size(1);
  r.offsets = Lattice::Fine().WindowOffsets(window_, P_s.options());
  r.stride = kFineStride;
  r.centre = SnapToFineCell(P_t);
  const int64_t K = r.offsets.size(0);
  // Source window centred exactly on P_s (bilinear), target window on the snapped P_t.
  auto w0 = SampleWindows(m3_0, P_s, r.offsets).flatten(0, 1);  // [B*N, K, C]
  auto w1 = SampleWindows(m3_1, r.centre, r.offsets).flatten(0, 1);
  const torch::Tensor none;
  const auto y0 = self_(w0, w0, none, none, none), y1 = self_(w1, w1, none, none, none);
  w0 = cross_(y0, y1, none, none, none);
  w1 = cross_(y1, y0, none, none, none);
  const auto centre = w0.select(1, K / 2);  // [B*N, C]
  const int64_t C = centre.size(-1);
  const auto logits = torch::matmul(w1, centre.unsqueeze(-1)).squeeze(-1) / std::sqrt(double(C));
  FlopCount::Add(2.0 * B * N * K * C);
  const auto heat = torch::softmax(logits, -1);  // [B*N, K]
  const auto expected = torch::matmul(heat.unsqueeze(1), w1).squeeze(1);
  r.weights = heat.view({B, N, K});
  r.P_t = r.centre +
          WindowSoftArgmax(r.weights, r.offsets, r.stride, SoftArgmaxRadius(*this, peak_radius_));
  r.conf = torch::sigmoid(CountedLinear(conf_, torch::cat({centre, expected}, -1))).view({B, N});
  return r;
}

}  // namespace eto::model
