#include "eto/model/hypothesis_geometry.h"

#include <gtest/gtest.h>

#include "eto/model/grid.h"

namespace eto::model {
namespace {

torch::Tensor Pt(double x, double y) { return torch::tensor({x, y}, torch::kDouble); }

TEST(HypothesisGeometry, DecodeShapeRanges) {
  auto s = DecodeShape(torch::full({6}, 0.5, torch::kDouble));
  EXPECT_NEAR(s.scale.item<double>(), 1.0, 1e-12);
  EXPECT_NEAR(s.rotation.item<double>(), 0.0, 1e-12);
  EXPECT_NEAR(s.q.abs().max().item<double>(), 0.0, 1e-12);
  s = DecodeShape(torch::zeros({6}, torch::kDouble));
  EXPECT_NEAR(s.scale.item<double>(), 1.0 / 8.0, 1e-12);
  EXPECT_NEAR(s.rotation.item<double>(), -M_PI, 1e-12);
  s = DecodeShape(torch::ones({6}, torch::kDouble));
  EXPECT_NEAR(s.scale.item<double>(), 8.0, 1e-12);
  EXPECT_NEAR(s.q[0].item<double>(), 0.5, 1e-12);
}

TEST(HypothesisGeometry, KnownParametersMapCornersAsSpecified) {
  // Cell (row 1, col 2) of the coarse grid; target p_t; s = 2, r = 90 deg, Q = 0.
  const auto c_s = Pt(CellCentre(2, kCoarseStride), CellCentre(1, kCoarseStride));
  EXPECT_DOUBLE_EQ(c_s[0].item<double>(), 79.5);
  const auto p_t = Pt(200, 100);
  HypothesisShape shape{torch::tensor(2.0, torch::kDouble), torch::tensor(M_PI / 2, torch::kDouble),
                        torch::zeros({4}, torch::kDouble)};
  const auto B_t = ReferenceTargets(p_t, shape);  // [4, 2]
  // Corner (-16, -16) scaled by 2 -> (-32, -32), rotated 90 deg (x -> y): (32, -32).
  EXPECT_TRUE(torch::allclose(B_t[0], Pt(232, 68)));
  EXPECT_TRUE(torch::allclose(B_t[2], Pt(168, 132)));
  const auto H = HypothesisHomography(c_s, p_t, shape);
  const auto mapped = geometry::ApplyHomographies(H, ReferenceSources(c_s));
  EXPECT_TRUE(torch::allclose(mapped, B_t, 1e-9, 1e-9));
  EXPECT_TRUE(torch::allclose(geometry::ApplyHomographies(H, c_s.unsqueeze(0)), p_t.unsqueeze(0)));

  // A non-zero Q: (16 I + Q) applied to the corner signs before s R.
  shape = {torch::tensor(1.0, torch::kDouble), torch::tensor(0.0, torch::kDouble),
           torch::tensor({0.5, 0.0, 0.25, -0.5}, torch::kDouble)};
  const auto B = ReferenceTargets(p_t, shape);
  // Corner (+1, +1): (16 + 0.5, 0.25 + 16 - 0.5) = (16.5, 15.75).
  EXPECT_TRUE(torch::allclose(B[2], Pt(216.5, 115.75)));
}

TEST(HypothesisGeometry, ClosedFormEqualsDlt) {
  torch::manual_seed(0);
  const int64_t n = 64;
  const auto c_s = torch::rand({n, 2}, torch::kDouble) * 600;
  const auto p_t = torch::rand({n, 2}, torch::kDouble) * 600;
  const auto shape = DecodeShape(torch::rand({n, 6}, torch::kDouble));
  const auto H_closed = HypothesisHomography(c_s, p_t, shape);
  const auto H_dlt =
      geometry::HomographyFromFourPoints(ReferenceSources(c_s), ReferenceTargets(p_t, shape));
  EXPECT_TRUE(torch::allclose(H_closed, H_dlt, 1e-6, 1e-6))
      << (H_closed - H_dlt).abs().max().item<double>();
  // And the DLT recovers a genuinely projective homography too.
  const auto H_true =
      torch::tensor({{1.1, 0.2, 5.0}, {-0.1, 0.9, 3.0}, {1e-3, -2e-3, 1.0}}, torch::kDouble);
  const auto src =
      torch::tensor({{0.0, 0.0}, {100.0, 0.0}, {100.0, 80.0}, {0.0, 80.0}}, torch::kDouble);
  const auto H = geometry::HomographyFromFourPoints(src, geometry::ApplyHomographies(H_true, src));
  EXPECT_TRUE(torch::allclose(H, H_true, 1e-9, 1e-9));
}

TEST(HypothesisGeometry, GroupwiseCorrelationEqualsNaiveLoop) {
  torch::manual_seed(1);
  const int64_t B = 2, N = 3, K = 25, C = 16, G = 4;
  const auto f = torch::randn({B, N, C});
  const auto t = torch::randn({B, N, K, C});
  const auto out = GroupwiseCorrelation(f, t, G);
  ASSERT_EQ(out.sizes(), (torch::IntArrayRef{B, N, G, K}));
  auto fa = f.accessor<float, 3>();
  auto ta = t.accessor<float, 4>();
  auto oa = out.accessor<float, 4>();
  for (int b = 0; b < B; ++b)
    for (int n = 0; n < N; ++n)
      for (int g = 0; g < G; ++g)
        for (int k = 0; k < K; ++k) {
          double sum = 0;
          for (int c = g * (C / G); c < (g + 1) * (C / G); ++c) sum += fa[b][n][c] * ta[b][n][k][c];
          EXPECT_NEAR(oa[b][n][g][k], sum / (C / G), 1e-5);
        }
}

}  // namespace
}  // namespace eto::model
