#include "eto/geometry/homography_tensor.h"

#include "eto/util/check.h"

namespace eto::geometry {

torch::Tensor HomographyFromFourPoints(const torch::Tensor& src, const torch::Tensor& dst) {
  ETO_CHECK(src.size(-2) == 4 && src.size(-1) == 2 && dst.sizes() == src.sizes(),
            "expected [.., 4, 2] point sets");
  const auto s = src.to(torch::kDouble), d = dst.to(torch::kDouble);
  const auto x = s.select(-1, 0), y = s.select(-1, 1);  // [.., 4]
  const auto u = d.select(-1, 0), v = d.select(-1, 1);
  const auto one = torch::ones_like(x), zero = torch::zeros_like(x);
  // Rows for u: [x y 1 0 0 0 -ux -uy], for v: [0 0 0 x y 1 -vx -vy].
  const auto ru = torch::stack({x, y, one, zero, zero, zero, -u * x, -u * y}, -1);
  const auto rv = torch::stack({zero, zero, zero, x, y, one, -v * x, -v * y}, -1);
  const auto M = torch::cat({ru, rv}, -2);                               // [.., 8, 8]
  const auto b = torch::cat({u, v}, -1).unsqueeze(-1);                   // [.., 8, 1]
  const auto h = torch::linalg::solve(M, b, /*left=*/true).squeeze(-1);  // [.., 8]
  return torch::cat({h, torch::ones_like(h.narrow(-1, 0, 1))}, -1)
      .unflatten(-1, {3, 3})
      .to(src.scalar_type());
}

torch::Tensor InsideImage(const torch::Tensor& p, std::array<int64_t, 2> size) {
  const auto x = p.select(-1, 0), y = p.select(-1, 1);
  return (x >= -0.5) & (x <= size[1] - 0.5) & (y >= -0.5) & (y <= size[0] - 0.5);
}

torch::Tensor ApplyHomographies(const torch::Tensor& H, const torch::Tensor& x) {
  const auto xh = torch::cat({x, torch::ones_like(x.narrow(-1, 0, 1))}, -1);  // [.., N, 3]
  const auto y = torch::matmul(xh, H.transpose(-1, -2));                      // [.., N, 3]
  return y.narrow(-1, 0, 2) / y.narrow(-1, 2, 1);
}

}  // namespace eto::geometry
