// Dense ground truth for training: where points of image 0 land in image 1, and whether
// that is known there.
#pragma once

#include <torch/torch.h>

#include <array>
#include <memory>
#include <utility>

#include "eto/data/homography_pairs.h"

namespace eto::data {

class GroundTruth {
 public:
  virtual ~GroundTruth() = default;
  // points0 [B, N, 2] pixels of image 0 -> (targets [B, N, 2] pixels of image 1, valid [B, N]).
  virtual std::pair<torch::Tensor, torch::Tensor> Map(const torch::Tensor& points0) const = 0;
  // Whether a point without a valid target is known to have none (off image 1, occluded):
  // true for dense truth. Sparse truth (depth known at a few points only) is false: there an
  // invalid point is unknown, and the losses must not teach "no match" at it.
  virtual bool Complete() const { return true; }
};

// x1 ~ H x0; valid where the target lies inside image 1 (h, w).
class HomographyGroundTruth final : public GroundTruth {
 public:
  HomographyGroundTruth(torch::Tensor H, std::array<int64_t, 2> size1)
      : H_(std::move(H)), size1_(size1) {}
  std::pair<torch::Tensor, torch::Tensor> Map(const torch::Tensor& points0) const override;

 private:
  torch::Tensor H_;  // [B, 3, 3]
  std::array<int64_t, 2> size1_;
};

// Two layers (data::ForegroundOptions): points of image 0 the foreground covers map by H_fg,
// the others by H. Valid where the target lies inside image 1, the point is clearly in one
// layer (not on the antialiased edge: coverage 0 or 1 at its nearest pixel), and a background
// point is not hidden by the foreground in image 1 (coverage 0 at its target).
class LayeredGroundTruth final : public GroundTruth {
 public:
  // H, H_fg [B, 3, 3]; mask0, mask1 [B, H, W] coverage in [0, 1] of image 0 / image 1.
  LayeredGroundTruth(torch::Tensor H, torch::Tensor H_fg, torch::Tensor mask0, torch::Tensor mask1)
      : H_(std::move(H)),
        H_fg_(std::move(H_fg)),
        mask0_(std::move(mask0)),
        mask1_(std::move(mask1)) {}
  std::pair<torch::Tensor, torch::Tensor> Map(const torch::Tensor& points0) const override;

 private:
  torch::Tensor H_, H_fg_, mask0_, mask1_;
};

// Reprojection through depth: X0 = z0 K0^-1 (x, y, 1), X1 = R X0 + t, x1 = K1 X1 / z1.
// Valid where image 0 has a depth (> 0), X1 lies in front of camera 1 and inside image 1,
// and image 1's own depth there agrees with z1 within `max_relative_error` (occlusion check).
// Depths are looked up at the nearest pixel (no interpolation across depth edges). K1 may be
// any 3x3 matrix whose last row is (0, 0, 1) (an in-plane rotation or zoom of image 1 folded
// into it). `complete`: false for sparse depth (GroundTruth::Complete).
class DepthGroundTruth final : public GroundTruth {
 public:
  // depth [B, H, W] (any unit, 0 = unknown), K [B, 3, 3], T_0to1 [B, 4, 4].
  DepthGroundTruth(torch::Tensor depth0, torch::Tensor depth1, torch::Tensor K0, torch::Tensor K1,
                   torch::Tensor T_0to1, double max_relative_error = 0.1, bool complete = true)
      : depth0_(std::move(depth0)),
        depth1_(std::move(depth1)),
        K0_(std::move(K0)),
        K1_(std::move(K1)),
        T_(std::move(T_0to1)),
        max_relative_error_(max_relative_error),
        complete_(complete) {}
  std::pair<torch::Tensor, torch::Tensor> Map(const torch::Tensor& points0) const override;
  bool Complete() const override { return complete_; }

 private:
  torch::Tensor depth0_, depth1_, K0_, K1_, T_;
  double max_relative_error_;
  bool complete_;
};

// The ground truth of a synthetic batch: LayeredGroundTruth when it has a foreground layer,
// else HomographyGroundTruth.
std::unique_ptr<GroundTruth> PairGroundTruth(const PairBatch& batch);

}  // namespace eto::data
