#include "eto/data/ground_truth.h"

#include "eto/geometry/homography_tensor.h"

namespace eto::data {

namespace {

// Values of maps [B, H, W] at the nearest pixels of points [B, N, 2]; 0 outside.
torch::Tensor Nearest(const torch::Tensor& map, const torch::Tensor& points) {
  const int64_t B = map.size(0), h = map.size(1), w = map.size(2);
  const auto x = torch::floor(points.select(-1, 0) + 0.5).to(torch::kLong);
  const auto y = torch::floor(points.select(-1, 1) + 0.5).to(torch::kLong);
  const auto inside = (x >= 0) & (x < w) & (y >= 0) & (y < h);
  const auto index = y.clamp(0, h - 1) * w + x.clamp(0, w - 1);
  return torch::gather(map.reshape({B, h * w}), 1, index) * inside.to(map.scalar_type());
}

}  // namespace

std::pair<torch::Tensor, torch::Tensor> HomographyGroundTruth::Map(const torch::Tensor& p) const {
  const auto q = geometry::ApplyHomographies(H_.to(p.scalar_type()), p);
  return {q, geometry::InsideImage(q, size1_) & torch::isfinite(q).all(-1)};
}

std::pair<torch::Tensor, torch::Tensor> LayeredGroundTruth::Map(const torch::Tensor& p) const {
  constexpr double kClear = 0.01;  // coverage below this is "none", above 1 - this "all"
  const auto m0 = Nearest(mask0_.to(p.scalar_type()), p);  // [B, N]
  const auto fg = m0 >= 1 - kClear;
  const auto q =
      torch::where(fg.unsqueeze(-1), geometry::ApplyHomographies(H_fg_.to(p.scalar_type()), p),
                   geometry::ApplyHomographies(H_.to(p.scalar_type()), p));
  const std::array<int64_t, 2> size1{mask1_.size(1), mask1_.size(2)};
  const auto m1 = Nearest(mask1_.to(p.scalar_type()), q);
  const auto clear = fg | (m0 <= kClear);
  const auto visible = fg | (m1 <= kClear);
  return {q, geometry::InsideImage(q, size1) & torch::isfinite(q).all(-1) & clear & visible};
}

std::unique_ptr<GroundTruth> PairGroundTruth(const PairBatch& b) {
  if (b.mask0.defined()) return std::make_unique<LayeredGroundTruth>(b.H, b.H_fg, b.mask0, b.mask1);
  return std::make_unique<HomographyGroundTruth>(
      b.H, std::array<int64_t, 2>{b.image1.size(2), b.image1.size(3)});
}

std::pair<torch::Tensor, torch::Tensor> DepthGroundTruth::Map(const torch::Tensor& p) const {
  const auto opts = p.options();
  const auto z0 = Nearest(depth0_.to(opts.dtype()), p);  // [B, N]
  const auto ones = torch::ones_like(z0);
  const auto xh = torch::stack({p.select(-1, 0), p.select(-1, 1), ones}, -1);  // [B, N, 3]
  const auto rays = torch::matmul(xh, torch::inverse(K0_.to(opts.dtype())).transpose(1, 2));
  const auto X0 = rays * z0.unsqueeze(-1);
  const auto T = T_.to(opts.dtype());
  const auto R = T.narrow(1, 0, 3).narrow(2, 0, 3), t = T.narrow(1, 0, 3).select(2, 3);
  const auto X1 = torch::matmul(X0, R.transpose(1, 2)) + t.unsqueeze(1);  // [B, N, 3]
  const auto z1 = X1.select(-1, 2);
  const auto proj = torch::matmul(X1, K1_.to(opts.dtype()).transpose(1, 2));
  const auto q = proj.narrow(-1, 0, 2) / proj.narrow(-1, 2, 1).clamp_min(1e-9);
  const std::array<int64_t, 2> size1{depth1_.size(1), depth1_.size(2)};
  const auto d1 = Nearest(depth1_.to(opts.dtype()), q);
  const auto consistent = (d1 > 0) & ((d1 - z1).abs() < max_relative_error_ * z1);
  const auto valid = (z0 > 0) & (z1 > 0) & geometry::InsideImage(q, size1) & consistent;
  return {q, valid};
}

}  // namespace eto::data
