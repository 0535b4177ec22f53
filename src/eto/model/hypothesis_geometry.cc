#include "eto/model/hypothesis_geometry.h"

#include <cmath>

#include "eto/geometry/homography_tensor.h"
#include "eto/util/check.h"

namespace eto::model {

namespace {

// Corner signs (+-1, +-1) in the order of the reference points: [4, 2].
torch::Tensor CornerSigns(const torch::TensorOptions& o) {
  return torch::tensor({-1.0, -1.0, 1.0, -1.0, 1.0, 1.0, -1.0, 1.0}, o).view({4, 2});
}

// The linear part A = s R(r) (I + Q / 16) [.., 2, 2].
torch::Tensor LinearPart(const HypothesisShape& shape) {
  const auto c = torch::cos(shape.rotation), s = torch::sin(shape.rotation);
  const auto R = torch::stack({torch::stack({c, -s}, -1), torch::stack({s, c}, -1)}, -2);
  const auto I = torch::eye(2, shape.q.options());
  const auto Q = shape.q.unflatten(-1, {2, 2});
  return shape.scale.unsqueeze(-1).unsqueeze(-1) * torch::matmul(R, I + Q / kReferenceHalfSide);
}

}  // namespace

HypothesisShape DecodeShape(const torch::Tensor& b) {
  ETO_CHECK(b.size(-1) == 6, "shape head gives {} values, expected 6", b.size(-1));
  HypothesisShape s;
  s.scale = torch::pow(64.0, b.select(-1, 0) - 0.5);
  s.rotation = (b.select(-1, 1) - 0.5) * (2.0 * M_PI);
  s.q = b.narrow(-1, 2, 4) - 0.5;
  return s;
}

torch::Tensor ReferenceSources(const torch::Tensor& c_s) {
  return c_s.unsqueeze(-2) + kReferenceHalfSide * CornerSigns(c_s.options());
}

torch::Tensor ReferenceTargets(const torch::Tensor& p_t, const HypothesisShape& shape) {
  const auto A = LinearPart(shape);                                // [.., 2, 2]
  const auto d = kReferenceHalfSide * CornerSigns(p_t.options());  // [4, 2]
  // B_t[k] = p_t + A d_k  ->  p_t + d A^T
  return p_t.unsqueeze(-2) + torch::matmul(d, A.transpose(-1, -2));
}

torch::Tensor HypothesisHomography(const torch::Tensor& c_s, const torch::Tensor& p_t,
                                   const HypothesisShape& shape) {
  const auto A = LinearPart(shape);                                      // [.., 2, 2]
  const auto t = p_t - torch::matmul(A, c_s.unsqueeze(-1)).squeeze(-1);  // [.., 2]
  const auto top = torch::cat({A, t.unsqueeze(-1)}, -1);                 // [.., 2, 3]
  auto bottom = torch::zeros_like(top.narrow(-2, 0, 1));                 // [.., 1, 3]
  bottom.select(-1, 2).fill_(1.0);
  return torch::cat({top, bottom}, -2);
}

torch::Tensor GroupwiseCorrelation(const torch::Tensor& f, const torch::Tensor& t, int groups) {
  const int64_t C = f.size(-1);
  ETO_CHECK(groups > 0 && C % groups == 0, "{} channels do not split into {} groups", C, groups);
  const auto fg = f.unflatten(-1, {groups, C / groups});  // [B, N, G, C/G]
  const auto tg = t.unflatten(-1, {groups, C / groups});  // [B, N, K, G, C/G]
  // out[b,n,g,k] = mean_c fg[b,n,g,c] tg[b,n,k,g,c]
  return torch::einsum("bngc,bnkgc->bngk", {fg, tg}) / static_cast<double>(C / groups);
}

}  // namespace eto::model
