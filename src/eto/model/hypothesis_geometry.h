// The geometry of ETO's homography hypotheses (paper Sec. 3.3), as batched tensor ops.
//
// Each 1/32 source cell i predicts a target position p_t, a scale s, a rotation r and a
// 2x2 "perspective" matrix Q. Its four reference points are the cell corners
// B_s = c_s + 16 (+-1, +-1); their targets are
//     B_t = p_t + s R(r) (16 I + Q) (+-1, +-1),
// and H_i is the homography taking B_s to B_t. Every corner sees the same linear map, so
// H_i is affine, A = s R(r) (I + Q / 16), with translation p_t - A c_s: built here in
// closed form; the general 4-point DLT is kept to check it.
#pragma once

#include <torch/torch.h>

#include <array>

#include "eto/geometry/homography_tensor.h"

namespace eto::model {

// Decoded hypothesis shape parameters from the shape head's sigmoid outputs b [.., 6]:
// s = 64^(b0 - 0.5) in [1/8, 8], r = (b1 - 0.5) 2 pi, q = b[2:6] - 0.5 (authors' code).
struct HypothesisShape {
  torch::Tensor scale;     // [..]
  torch::Tensor rotation;  // [..] radians
  torch::Tensor q;         // [.., 4] row-major 2x2 Q
};
HypothesisShape DecodeShape(const torch::Tensor& b);

// Half the side of a coarse cell: the reference points sit at the centre +- this.
constexpr double kReferenceHalfSide = 16.0;

// The four reference-point targets B_t [.., 4, 2] (corner order (-,-), (+,-), (+,+), (-,+)).
torch::Tensor ReferenceTargets(const torch::Tensor& p_t, const HypothesisShape& shape);
// The four reference points B_s [.., 4, 2] around the source cell centres c_s [.., 2].
torch::Tensor ReferenceSources(const torch::Tensor& c_s);

// Closed-form H [.., 3, 3] from source centres c_s [.., 2], targets p_t [.., 2] and shape.
torch::Tensor HypothesisHomography(const torch::Tensor& c_s, const torch::Tensor& p_t,
                                   const HypothesisShape& shape);

// Group-wise correlation (paper Eq. for c_i): source features f [B, N, C] against K
// candidate target features t [B, N, K, C], channels split into `groups` groups of C/groups:
// out[b, n, g, k] = mean over channels c of group g of f[b, n, c] * t[b, n, k, c]
// -> [B, N, groups, K].
torch::Tensor GroupwiseCorrelation(const torch::Tensor& f, const torch::Tensor& t, int groups);

}  // namespace eto::model
