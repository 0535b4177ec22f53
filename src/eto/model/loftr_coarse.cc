#include "eto/model/loftr_coarse.h"

#include "eto/model/grid.h"
#include "eto/model/hypothesis_head.h"
#include "eto/model/layers.h"

namespace eto::model {

LoftrCoarseMatches LoftrCoarseMatching(const torch::Tensor& m0, const torch::Tensor& m1,
                                       std::array<int64_t, 2> grid0, std::array<int64_t, 2> grid1,
                                       const torch::Tensor& valid0, const torch::Tensor& valid1,
                                       double temperature) {
  const int64_t B = m0.size(0), d = m0.size(2);
  LoftrCoarseMatches out;
  const double scale = 1.0 / (d * temperature);
  auto sim = torch::matmul(m0, m1.transpose(1, 2)) * scale;  // [B, N0, N1]
  FlopCount::Add(2.0 * sim.numel() * d);
  const auto pair_valid = valid0.unsqueeze(2) & valid1.unsqueeze(1);
  sim = sim.masked_fill(~pair_valid, -1e9);
  out.confidence = torch::softmax(sim, 1) * torch::softmax(sim, 2);
  const auto [best, j] = out.confidence.max(2);              // [B, N0]
  const auto col_best = std::get<0>(out.confidence.max(1));  // [B, N1]
  const auto mutual = best == torch::gather(col_best, 1, j);
  const auto centres0 =
      GridCentres(grid0[0], grid0[1], kMiddleStride, m0.options()) + kAnchorOffset;
  const auto centres1 =
      GridCentres(grid1[0], grid1[1], kMiddleStride, m0.options()) + kAnchorOffset;
  out.P_s = centres0.expand({B, -1, 2});
  out.P_t = centres1.index_select(0, j.flatten()).view({B, -1, 2});
  out.conf = best * (mutual & pair_valid.any(2)).to(best.scalar_type());
  return out;
}

}  // namespace eto::model
