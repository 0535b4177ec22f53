#include "eto/model/transformer.h"

namespace eto::model {

AttentionLayerImpl::AttentionLayerImpl(int dim, int heads, bool linear)
    : heads_(heads), linear_(linear) {
  const auto projection = [this, dim](const char* name) {
    return FusedLinear(
        register_module(name, torch::nn::Linear(torch::nn::LinearOptions(dim, dim).bias(false))));
  };
  q_ = projection("q");
  k_ = projection("k");
  v_ = projection("v");
  merge_ = projection("merge");
  mlp_ = register_module("mlp", Mlp(std::vector<int>{2 * dim, 2 * dim, dim}));
}

torch::Tensor AttentionLayerImpl::forward(const torch::Tensor& x, const torch::Tensor& source,
                                          const torch::Tensor& x_pe, const torch::Tensor& source_pe,
                                          const torch::Tensor& source_valid) {
  const auto xq = x_pe.defined() ? x + x_pe : x;
  const auto sk = source_pe.defined() ? source + source_pe : source;
  const auto q = SplitHeads(q_(xq), heads_);      // [B, H, N, D]
  const auto k = SplitHeads(k_(sk), heads_);      // [B, H, M, D]
  const auto v = SplitHeads(v_(source), heads_);  // [B, H, M, D]
  const auto a =
      linear_ ? LinearAttention(q, k, v, source_valid) : SoftmaxAttention(q, k, v, source_valid);
  const auto message = merge_(MergeHeads(a));  // [B, N, d]
  return x + mlp_(torch::cat({x, message}, -1));
}

void AttentionLayerImpl::Fuse() {
  for (FusedLinear* l : {&q_, &k_, &v_, &merge_}) l->Fuse();
}

void AttentionLayerImpl::Unfuse() {
  for (FusedLinear* l : {&q_, &k_, &v_, &merge_}) l->Unfuse();
}

CoarseTransformerImpl::CoarseTransformerImpl(int dim, int heads, int pairs, bool linear) {
  pe_ = register_module("pos", PositionEncoding(dim));
  for (int i = 0; i < pairs; ++i) {
    self_.push_back(
        register_module("self" + std::to_string(i), AttentionLayer(dim, heads, linear)));
    cross_.push_back(
        register_module("cross" + std::to_string(i), AttentionLayer(dim, heads, linear)));
  }
}

std::pair<torch::Tensor, torch::Tensor> CoarseTransformerImpl::forward(
    torch::Tensor x0, torch::Tensor x1, std::array<int64_t, 2> grid0, std::array<int64_t, 2> grid1,
    const torch::Tensor& valid0, const torch::Tensor& valid1) {
  const auto pe0 = pe_(grid0[0], grid0[1], x0.options());
  if (grid0 == grid1) {
    // Same token grid: run both images as one batch; cross layers see the halves swapped.
    const int64_t B = x0.size(0);
    const auto swap = [B](const torch::Tensor& t) {
      return torch::cat({t.narrow(0, B, B), t.narrow(0, 0, B)}, 0);
    };
    auto x = torch::cat({x0, x1}, 0);
    torch::Tensor valid, valid_swapped;
    if (valid0.defined() || valid1.defined()) {
      // An undefined mask is all keys valid.
      const auto keys = [](const torch::Tensor& v, const torch::Tensor& tokens) {
        return v.defined() ? v
                           : torch::ones({tokens.size(0), tokens.size(1)},
                                         tokens.options().dtype(torch::kBool));
      };
      const auto v0 = keys(valid0, x0), v1 = keys(valid1, x1);
      valid = torch::cat({v0, v1}, 0);
      valid_swapped = torch::cat({v1, v0}, 0);
    }
    for (size_t i = 0; i < self_.size(); ++i) {
      x = self_[i](x, x, pe0, pe0, valid);
      x = cross_[i](x, swap(x), pe0, pe0, valid_swapped);
    }
    return {x.narrow(0, 0, B), x.narrow(0, B, B)};
  }
  const auto pe1 = pe_(grid1[0], grid1[1], x1.options());
  for (size_t i = 0; i < self_.size(); ++i) {
    auto y0 = self_[i](x0, x0, pe0, pe0, valid0);
    auto y1 = self_[i](x1, x1, pe1, pe1, valid1);
    x0 = cross_[i](y0, y1, pe0, pe1, valid1);
    x1 = cross_[i](y1, y0, pe1, pe0, valid0);
  }
  return {x0, x1};
}

}  // namespace eto::model
