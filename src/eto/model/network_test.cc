// The ETO network: every variant runs, the segmentation and refinement do what the paper
// says when their weights are set by hand, weights round-trip, inference is deterministic
// and keeps the pixel convention for sizes that are not multiples of 32.
#include "eto/model/network.h"

#include <ATen/Parallel.h>
#include <ATen/autocast_mode.h>
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <cstring>
#include <random>
#include <tuple>

#include "eto/matching/eto_matcher.h"
#include "eto/model/grid.h"
#include "eto/model/image_tensor.h"
#include "eto/model/layers.h"
#include "eto/model/transformer.h"
#include "eto/model/weights.h"
#include "eto/testing/mutate.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto::model {
namespace {

EtoConfig Tiny(const std::string& variant = "full") {
  EtoConfig c = EtoConfig::Preset("tiny");
  c.ApplyVariant(variant);
  return c;
}

TEST(EtoConfig, PresetsVariantsAndJsonRoundTrip) {
  for (const auto& preset : EtoConfig::PresetNames()) {
    for (const auto& variant : EtoConfig::VariantNames()) {
      EtoConfig c = EtoConfig::Preset(preset);
      c.ApplyVariant(variant);
      EXPECT_NO_THROW(c.Check()) << preset << " " << variant;
      EXPECT_EQ(c.VariantName(), variant);
      EXPECT_EQ(ToJson(ConfigFromJson(ToJson(c))), ToJson(c));
    }
  }
  EXPECT_THROW(EtoConfig::Preset("huge"), InvalidInput);
  EtoConfig c;
  EXPECT_THROW(c.ApplyVariant("nope"), InvalidInput);
  c.d_model = 250;  // not divisible by 4 heads
  EXPECT_THROW(c.Check(), InvalidInput);
  auto j = ToJson(EtoConfig{});
  j["surprise"] = 1;
  EXPECT_THROW(ConfigFromJson(j), InvalidInput);
}

TEST(EtoNetwork, EveryVariantRunsOnDifferentImageSizes) {
  torch::manual_seed(0);
  const auto a = torch::randn({1, 3, 96, 128}), b = torch::randn({1, 3, 64, 160});
  for (const auto& variant : EtoConfig::VariantNames()) {
    EtoNetwork net(Tiny(variant));
    net->eval();
    torch::NoGradGuard ng;
    StageTimes times;
    const NetworkOutput out = net->forward(a, b, {90, 120}, {64, 150}, &times);
    const int64_t units = (96 / 8) * (128 / 8);
    EXPECT_EQ(out.P_s.sizes(), (torch::IntArrayRef{1, units, 2})) << variant;
    EXPECT_EQ(out.P_t.sizes(), (torch::IntArrayRef{1, units, 2})) << variant;
    EXPECT_EQ(out.keep.sizes(), (torch::IntArrayRef{1, units})) << variant;
    EXPECT_TRUE(torch::isfinite(out.P_t).all().item<bool>()) << variant;
    EXPECT_TRUE(times.count("backbone") && times.count("transformer")) << variant;
    // Source positions are the unit anchors: 8 c + 4.5.
    EXPECT_FLOAT_EQ(out.P_s[0][1][0].item<float>(), UnitAnchor(1)) << variant;
    EXPECT_FLOAT_EQ(out.P_s[0][0][1].item<float>(), UnitAnchor(0)) << variant;
    EXPECT_FLOAT_EQ(UnitAnchor(1), 12.5f);
  }
}

// The hypothesis head's one-pass window correlation (inference) gives the tensor path's
// hypotheses (training), windows cut by the grid's edges included.
TEST(HypothesisHead, FusedCorrelationEqualsTheTensorPath) {
  EtoConfig c = Tiny("full");
  HypothesisHead head(c);
  torch::manual_seed(3);
  const std::array<int64_t, 2> grid0{3, 4}, grid1{4, 5};
  const auto m1_0 = torch::randn({2, 12, c.d_model}), m1_1 = torch::randn({2, 20, c.d_model});
  auto valid1 = torch::ones({2, 20}, torch::kBool);
  valid1.narrow(1, 15, 5).fill_(false);  // the last row of image 1 is padding
  const Hypotheses reference = head(m1_0, m1_1, grid0, grid1, valid1);
  torch::NoGradGuard no_grad;
  const Hypotheses fused = head(m1_0, m1_1, grid0, grid1, valid1);
  EXPECT_TRUE(torch::equal(fused.best, reference.best));
  EXPECT_TRUE(torch::allclose(fused.p_t, reference.p_t, 1e-5, 1e-4));
  EXPECT_TRUE(torch::allclose(fused.conf, reference.conf, 1e-5, 1e-6));
  EXPECT_TRUE(torch::allclose(fused.H, reference.H, 1e-4, 1e-4));
  // Directly: the correlation itself, against GroupwiseCorrelation of the gathered window.
  const auto best = fused.best;
  const auto embed = torch::randn({c.corr_window * c.corr_window, c.d_model});
  const auto out = WindowCorrelation(m1_0, m1_1, best, embed, grid1, c.corr_window, c.corr_groups);
  const int64_t K = c.corr_window * c.corr_window, r = c.corr_window / 2;
  auto window = torch::zeros({2, 12, K, c.d_model});
  for (int64_t b = 0; b < 2; ++b)
    for (int64_t n = 0; n < 12; ++n)
      for (int64_t k = 0; k < K; ++k) {
        const int64_t cell = best[b][n].item<int64_t>();
        const int64_t y = cell / grid1[1] + k / c.corr_window - r;
        const int64_t x = cell % grid1[1] + k % c.corr_window - r;
        window[b][n][k] = embed[k];
        if (y >= 0 && y < grid1[0] && x >= 0 && x < grid1[1])
          window[b][n][k] += m1_1[b][y * grid1[1] + x];
      }
  const auto expected = GroupwiseCorrelation(m1_0, window, c.corr_groups).flatten(2);
  EXPECT_TRUE(torch::allclose(out, expected, 1e-5, 1e-5));
}

TEST(Segmentation, PicksThePlantedHypothesis) {
  EtoConfig c = Tiny("full");  // m2_dim 16, d_model 32, seg_dim 16
  Segmentation seg(c);
  torch::NoGradGuard ng;
  // Identity projections and zero position embeddings: the score is the cosine between a
  // unit's M2 feature and the first 16 channels of each candidate cell's M1 feature.
  for (auto& p : seg->named_parameters()) p.value().zero_();
  for (auto& p : seg->named_parameters()) {
    if (p.key() == "unit_proj.weight") p.value().copy_(torch::eye(16));
    if (p.key() == "cell_proj.weight") p.value().narrow(1, 0, 16).copy_(torch::eye(16));
    if (p.key() == "log_scale") p.value().fill_(std::log(10.0));
  }
  // A 3x3 coarse grid (96x96 pixels); every cell has a distinct one-hot M1 feature.
  const std::array<int64_t, 2> grid{3, 3};
  auto m1 = torch::zeros({1, 9, 32});
  for (int i = 0; i < 9; ++i) m1[0][i][i] = 1.0;
  // Unit (row 5, col 6) lies in cell (1, 1) (index 4); plant cell (0, 2) (index 2), which is
  // its candidate n = 2 (dy = -1, dx = +1).
  auto m2 = torch::zeros({1, 16, 12, 12});
  m2.index_put_({0, torch::indexing::Slice(), 5, 6}, m1[0][2].narrow(0, 0, 16));
  Hypotheses hyp;
  hyp.conf = torch::linspace(0.1, 0.9, 9).unsqueeze(0);
  hyp.H = torch::eye(3).repeat({1, 9, 1, 1});
  for (int i = 0; i < 9; ++i) hyp.H[0][i][0][2] = 100.0 * i;  // cell i shifts x by 100 i
  const Segmented s = seg(m2, m1, grid, hyp);
  const int64_t unit = 5 * 12 + 6;
  EXPECT_EQ(s.pick[0][unit].item<int64_t>(), 2);
  EXPECT_NEAR(s.P_t[0][unit][0].item<float>(), UnitAnchor(6) + 200.0, 1e-4);
  EXPECT_NEAR(s.P_t[0][unit][1].item<float>(), UnitAnchor(5), 1e-4);
  EXPECT_NEAR(s.conf[0][unit].item<float>(), 0.3f, 1e-6);
  // Candidates outside the grid are never picked: a corner unit has 4 valid candidates.
  EXPECT_EQ(s.cand_valid[0].sum().item<int64_t>(), 4);
  EXPECT_TRUE(torch::gather(s.cand_valid.unsqueeze(0), 2, s.pick.unsqueeze(-1)).all().item<bool>());
}

// seg_verify: the candidate whose hypothesis maps the unit onto the point of image 1 with the
// unit's own M2 feature wins, whatever the learned (image-0) scores say.
TEST(Segmentation, VerifiedScoresPickTheHypothesisThatLandsOnALookAlike) {
  EtoConfig c = Tiny("full");
  c.seg_verify = true;
  torch::manual_seed(5);
  Segmentation seg(c);
  torch::NoGradGuard ng;
  const std::array<int64_t, 2> grid{3, 3};
  const auto m1 = torch::randn({1, 9, 32});
  const auto m2_0 = torch::randn({1, 16, 12, 12});
  const auto m2_1 = torch::roll(m2_0, {2}, {3});  // image 1 = image 0 moved 16 px right
  Hypotheses hyp;
  hyp.conf = torch::full({1, 9}, 0.5);
  hyp.H = torch::eye(3).repeat({1, 9, 1, 1});  // every cell: "no motion" (wrong)...
  hyp.H[0][2][0][2] = 16.0;                    // ...but cell (0, 2): the true motion
  const int64_t unit = 5 * 12 + 6;             // in cell (1, 1); cell (0, 2) is its candidate 2
  const Segmented s = seg(m2_0, m1, grid, hyp, m2_1);
  EXPECT_EQ(s.pick[0][unit].item<int64_t>(), 2);
  EXPECT_NEAR(s.P_t[0][unit][0].item<float>(), UnitAnchor(6) + 16.0, 1e-4);
  // The true candidate's score is the learned scale times a cosine near 1 (bilinear reads
  // 7/8 of the unit's own feature).
  EXPECT_GT(s.scores[0][unit][2].item<float>(), 0.8 * 10.0);
  // Without image 1's features the learned scores decide (the coarse-only path).
  EXPECT_FALSE(torch::equal(seg(m2_0, m1, grid, hyp).scores, s.scores));

  // Arbitrary hypotheses (targets inside, across the border and far outside; a batch of two):
  // the scores are the cosine with grid_sample's bilinear read (zeros padding), times the scale.
  Hypotheses any;
  any.conf = torch::full({2, 9}, 0.5);
  any.H = torch::eye(3).repeat({2, 9, 1, 1});
  any.H.select(-1, 2).narrow(-1, 0, 2).copy_(torch::randn({2, 9, 2}) * 40);
  any.H.select(-2, 2).narrow(-1, 0, 2).copy_(torch::randn({2, 9, 2}) * 1e-3);
  const auto f0 = torch::randn({2, 16, 12, 12}), f1 = torch::randn({2, 16, 12, 12});
  const Segmented v = seg(f0, m1.expand({2, 9, 32}), grid, any, f1);
  const auto H =
      torch::gather(any.H, 1, v.cand_cell.reshape({1, -1, 1, 1}).expand({2, 144 * 9, 3, 3}))
          .view({2, 144, 9, 3, 3});
  const auto t = geometry::ApplyHomographies(H, v.P_s.unsqueeze(2).unsqueeze(3)).squeeze(3);
  const auto g = torch::stack(
      {(t.select(-1, 0) + 0.5) / 96 * 2 - 1, (t.select(-1, 1) + 0.5) / 96 * 2 - 1}, -1);
  namespace F = torch::nn::functional;
  const auto ref_b = F::grid_sample(f1, g,
                                    F::GridSampleFuncOptions()
                                        .mode(torch::kBilinear)
                                        .padding_mode(torch::kZeros)
                                        .align_corners(false));
  const auto ref = (F::normalize(f0.flatten(2), F::NormalizeFuncOptions().dim(1)).unsqueeze(-1) *
                    F::normalize(ref_b, F::NormalizeFuncOptions().dim(1)))
                       .sum(1) *
                   10.0;
  EXPECT_TRUE(torch::allclose(v.scores.masked_select(v.cand_valid.unsqueeze(0).expand({2, 144, 9})),
                              ref.masked_select(v.cand_valid.unsqueeze(0).expand({2, 144, 9})),
                              1e-4, 1e-4));
  // Inference reads the scores in one fused pass; with autograd on, the tensor path: the same.
  torch::Tensor with_grad;
  {
    torch::AutoGradMode on(true);
    with_grad = seg(f0, m1.expand({2, 9, 32}), grid, any, f1).scores.detach();
  }
  EXPECT_TRUE(torch::allclose(v.scores, with_grad, 1e-5, 1e-5));
}

TEST(Decoder, AnchorOnlyM3EqualsFullM3AtTheAnchors) {
  torch::manual_seed(2);
  const EtoConfig c = Tiny("full");
  Decoder decoder(c, 32);
  Backbone backbone(c);
  decoder->eval();
  backbone->eval();
  torch::NoGradGuard ng;
  const auto f = backbone(torch::randn({1, 3, 64, 96}));
  const auto coarse = torch::randn({1, c.d_model, 2, 3});
  const auto full = decoder(coarse, f, M3Mode::kFull).m3;        // [1, C, 32, 48]
  const auto anchors = decoder(coarse, f, M3Mode::kAnchors).m3;  // [1, C, 8, 12]
  ASSERT_EQ(anchors.sizes(), (torch::IntArrayRef{1, c.m3_dim, 8, 12}));
  using torch::indexing::None;
  using torch::indexing::Slice;
  const auto picked = full.index({Slice(), Slice(), Slice(2, None, 4), Slice(2, None, 4)});
  EXPECT_TRUE(torch::allclose(anchors, picked, 1e-5, 1e-5));
  // The anchor of unit 0 is the centre of 1/2 cell 2.
  EXPECT_DOUBLE_EQ(UnitAnchor(0), CellCentre(2, kFineStride));
}

// A decoder with batch norms that change something, fused for inference.
Decoder FusedDecoder(const EtoConfig& c) {
  Decoder decoder(c, 32);
  torch::NoGradGuard ng;
  for (auto& b : decoder->named_buffers())
    if (b.key().find("running_var") != std::string::npos)
      b.value().uniform_(0.5, 2.0);
    else if (b.key().find("running_mean") != std::string::npos)
      b.value().normal_(0, 0.3);
  decoder->eval();
  FuseForInference(*decoder);
  return decoder;
}

TEST(Decoder, FusedAnchorM3EqualsFullM3AtTheAnchors) {
  // Inference folds the BatchNorms, and the anchors' M3 then skips the upsampled 1/2 map.
  torch::manual_seed(3);
  const EtoConfig c = Tiny("full");
  Decoder decoder = FusedDecoder(c);
  Backbone backbone(c);
  torch::NoGradGuard ng;
  backbone->eval();
  for (const auto& [h, w] : {std::pair{64, 96}, std::pair{96, 64}}) {
    const auto f = backbone(torch::randn({1, 3, h, w}));
    const auto coarse = torch::randn({1, c.d_model, h / 32, w / 32});
    const auto full = decoder(coarse, f, M3Mode::kFull).m3;
    const auto anchors = decoder(coarse, f, M3Mode::kAnchors).m3;
    ASSERT_EQ(anchors.sizes(), (torch::IntArrayRef{1, c.m3_dim, h / 8, w / 8}));
    using torch::indexing::None;
    using torch::indexing::Slice;
    const auto picked = full.index({Slice(), Slice(), Slice(2, None, 4), Slice(2, None, 4)});
    EXPECT_TRUE(torch::allclose(anchors, picked, 1e-4, 1e-4))
        << (anchors - picked).abs().max().item<float>();
  }
}

// Inference's decoder (oneDNN kernels, the upsampling written into the concatenations, both
// images as one batch) computes what the torch path computes.
TEST(Decoder, FusedAndPairPathsEqualTheTorchPath) {
  torch::manual_seed(8);
  const EtoConfig c = Tiny("full");
  Decoder decoder = FusedDecoder(c);
  Backbone backbone(c);
  backbone->eval();
  const int64_t h = 64, w = 96;
  BackboneFeatures f0, f1;
  {
    torch::NoGradGuard ng;
    f0 = backbone(torch::randn({1, 3, h, w}));
    f1 = backbone(torch::randn({1, 3, h, w}));
  }
  const auto coarse0 = torch::randn({1, c.d_model, h / 32, w / 32});
  const auto coarse1 = torch::randn({1, c.d_model, h / 32, w / 32});
  // Autograd on: torch's upsampling, concatenations and convolutions.
  const auto ref0 = decoder(coarse0, f0, M3Mode::kAnchors), ref1 = decoder(coarse1, f1);
  torch::NoGradGuard ng;
  const auto close = [](const torch::Tensor& a, const torch::Tensor& b) {
    return a.sizes() == b.sizes() && torch::allclose(a, b, 1e-4, 1e-4);
  };
  const auto single0 = decoder(coarse0, f0, M3Mode::kAnchors), single1 = decoder(coarse1, f1);
  EXPECT_TRUE(close(single0.m2, ref0.m2) && close(single0.m3, ref0.m3));
  EXPECT_TRUE(close(single1.m2, ref1.m2) && close(single1.m3, ref1.m3));
  const auto both = torch::cat({coarse0, coarse1}, 0);
  ASSERT_TRUE(decoder->PairApplies(both, f0, f1));
  const auto pair = decoder->forward_pair(both, f0, f1);
  EXPECT_TRUE(close(pair[0].m2, ref0.m2) && close(pair[0].m3, ref0.m3));
  EXPECT_TRUE(close(pair[1].m2, ref1.m2) && close(pair[1].m3, ref1.m3));
  // With each image's tap terms computed once, the decoder convolves only the upsampled maps,
  // as a pair and alone.
  ASSERT_EQ(decoder->TermsApply(f0), DnnlAvailable());
  if (decoder->TermsApply(f0)) {
    BackboneFeatures t0 = f0, t1 = f1;
    t0.decoder = decoder->ImageTerms(f0);
    t1.decoder = decoder->ImageTerms(f1);
    const auto p = decoder->forward_pair(both, t0, t1);
    EXPECT_TRUE(close(p[0].m2, ref0.m2) && close(p[0].m3, ref0.m3));
    EXPECT_TRUE(close(p[1].m2, ref1.m2) && close(p[1].m3, ref1.m3));
    const auto a0 = decoder(coarse0, t0, M3Mode::kAnchors), a1 = decoder(coarse1, t1);
    EXPECT_TRUE(close(a0.m2, ref0.m2) && close(a0.m3, ref0.m3));
    EXPECT_TRUE(close(a1.m2, ref1.m2) && close(a1.m3, ref1.m3));
    const auto none = decoder(coarse0, t0, M3Mode::kNone);
    EXPECT_TRUE(close(none.m2, ref0.m2) && !none.m3.defined());
  }
  BackboneFeatures smaller = f1;
  smaller.f2 = f1.f2.narrow(2, 0, h / 4);
  EXPECT_FALSE(decoder->PairApplies(both, f0, smaller));
}

// Target features k(x, y) = [x, y, x^2 + y^2, 1] per head at every lattice point; a query
// [a, b, -1/2, 0] / s^2 (times sqrt(4) for the attention's scaling) gives logits
// -|p - (a, b)|^2 / (2 s^2) + const: a Gaussian around the true target, whose soft-argmax is
// (a, b). Returns the refined target of one match whose coarse estimate is P_t.
Refined RefineWithHandSetAttention(UniRefinement& refine, const Lattice& lattice, int64_t h,
                                   int64_t w, double a, double b, double sigma,
                                   std::array<float, 2> P_t) {
  torch::NoGradGuard ng;
  for (auto& p : refine->named_parameters()) p.value().zero_();
  for (auto& p : refine->named_parameters())
    if (p.key() == "q.weight" || p.key() == "kv.weight") p.value().copy_(torch::eye(8));
  const auto centres = GridCentres(h, w, lattice.stride, torch::TensorOptions()) +
                       (lattice.origin - CellCentre(0, lattice.stride));  // [h*w, 2]
  const auto x = centres.select(1, 0), y = centres.select(1, 1);
  const auto k4 = torch::stack({x, y, x * x + y * y, torch::ones_like(x)}, 0);  // [4, h*w]
  const auto target = torch::cat({k4, k4}, 0).view({1, 8, h, w});
  const auto q4 = torch::tensor({a, b, -0.5, 0.0}, torch::kFloat) * (2.0 / (sigma * sigma));
  const auto query = torch::cat({q4, q4}).view({1, 1, 8});
  return refine(query, target, torch::tensor({{{P_t[0], P_t[1]}}}));
}

TEST(UniRefinement, RecoversSubPixelShiftWithHandSetAttention) {
  EtoConfig c = Tiny("full");  // m3_dim 8, 2 heads of 4 channels
  UniRefinement refine(c);
  // M3 of a 48 x 48 image; the coarse estimate is ~1 px off.
  const double a = 23.3, b = 20.8;
  const Refined r =
      RefineWithHandSetAttention(refine, Lattice::Fine(), 24, 24, a, b, 2.0, {24.4f, 19.6f});
  EXPECT_NEAR(r.centre[0][0][0].item<float>(), 24.5f, 1e-5);  // snapped to a 1/2 cell centre
  EXPECT_NEAR(r.P_t[0][0][0].item<float>(), a, 0.02);
  EXPECT_NEAR(r.P_t[0][0][1].item<float>(), b, 0.02);
  EXPECT_TRUE(r.conf.defined());
}

// The window attention (batched with autograd, fused without) equals the block written out
// match by match: keys W f_k + W e_k + b (f_k = 0 outside the map), per-head softmax,
// soft-argmax of the head-mean weights, the message and the fine confidence; on both
// lattices, windows crossing the border; two heads of 4, and four heads of 8 and of 16 (the
// shipped networks', which the fused path sums four heads at a time).
TEST(UniRefinement, EqualsANaivePerMatchComputation) {
  torch::manual_seed(11);
  for (const auto& [lattice, C, H] :
       {std::tuple{Lattice::Fine(), 8, 2}, std::tuple{Lattice::Middle(), 8, 2},
        std::tuple{Lattice::Fine(), 32, 4}, std::tuple{Lattice::Middle(), 64, 4}}) {
    SCOPED_TRACE(fmt::format("C {} H {}", C, H));
    const int D = C / H, window = 3;
    UniRefinement refine(C, window, H, lattice, true);
    {
      torch::NoGradGuard ng;
      for (auto& p : refine->parameters()) p.uniform_(-0.5, 0.5);
    }
    const int64_t h = 6, w = 7, N = 9;
    const auto target = torch::randn({1, C, h, w});
    const auto query = torch::randn({1, N, C});
    const auto P_t =
        torch::rand({1, N, 2}) * torch::tensor({w * lattice.stride, h * lattice.stride}) - 2.0;
    // With autograd (training): the batched products over gathered windows; without
    // (inference): the fused products read from the table rows. Both equal the naive loop.
    const Refined batched = refine(query, target, P_t);
    Refined fused;
    {
      torch::NoGradGuard ng;
      fused = refine(query, target, P_t);
    }
    ASSERT_TRUE(batched.P_t.requires_grad());
    ASSERT_FALSE(fused.P_t.requires_grad());
    auto params = refine->named_parameters();
    const auto Wq = params["q.weight"], bq = params["q.bias"], W = params["kv.weight"],
               b = params["kv.bias"], E = params["window_embed"];
    const auto offsets = lattice.WindowOffsets(window, torch::TensorOptions().dtype(torch::kFloat));
    for (const Refined& r : {batched, fused}) {
      for (int64_t n = 0; n < N; ++n) {
        const auto centre = lattice.Snap(P_t[0][n]);
        const auto q = torch::matmul(Wq, query[0][n]) + bq;
        std::vector<torch::Tensor> keys;
        for (int64_t k = 0; k < offsets.size(0); ++k) {
          const auto cell = torch::round((centre + offsets[k] - lattice.origin) / lattice.stride);
          const int64_t cx = cell[0].item<int64_t>(), cy = cell[1].item<int64_t>();
          const bool inside = cx >= 0 && cx < w && cy >= 0 && cy < h;
          const auto f = inside ? target[0].select(1, cy).select(1, cx) : torch::zeros({C});
          keys.push_back(torch::matmul(W, f) + torch::matmul(W, E[k]) + b);
        }
        const auto K = torch::stack(keys);  // [K, C]
        torch::Tensor mean_weights = torch::zeros({offsets.size(0)}), message = torch::zeros({C});
        for (int head = 0; head < H; ++head) {
          const auto Kh = K.narrow(1, head * D, D);
          const auto a =
              torch::softmax(torch::matmul(Kh, q.narrow(0, head * D, D)) / std::sqrt(D), 0);
          mean_weights += a / H;
          message.narrow(0, head * D, D).copy_(torch::matmul(a, Kh));
        }
        const auto P = centre + torch::matmul(mean_weights, offsets);
        const auto merged = torch::matmul(params["merge.weight"], message) + params["merge.bias"];
        const auto conf =
            torch::sigmoid(torch::matmul(params["conf.weight"], torch::cat({query[0][n], merged})) +
                           params["conf.bias"]);
        EXPECT_TRUE(torch::allclose(r.P_t[0][n], P, 1e-4, 1e-4)) << n;
        EXPECT_TRUE(torch::allclose(r.weights[0][n], mean_weights, 1e-5, 1e-5)) << n;
        EXPECT_NEAR(r.conf[0][n].item<float>(), conf.item<float>(), 1e-5) << n;
      }
    }
    // A batch of two pairs gives each pair's own result, on both paths.
    const auto target2 = torch::randn({1, C, h, w}), query2 = torch::randn({1, N, C});
    const auto P_t2 = P_t.flip(1);
    for (const bool grad : {true, false}) {
      torch::AutoGradMode mode(grad);
      const Refined both = refine(torch::cat({query, query2}), torch::cat({target, target2}),
                                  torch::cat({P_t, P_t2}));
      const Refined second = refine(query2, target2, P_t2);
      EXPECT_TRUE(torch::allclose(both.P_t[0], (grad ? batched : fused).P_t[0], 1e-5, 1e-5));
      EXPECT_TRUE(torch::allclose(both.P_t[1], second.P_t[0], 1e-5, 1e-5));
      EXPECT_TRUE(torch::allclose(both.conf[1], second.conf[0], 1e-5, 1e-5));
    }
  }
}

// The middle refinement: the same block on the M2 lattice (unit anchors, 8 px apart) brings
// a coarse target that is 17 px off back to the truth, from where the M3 window (+-6 px)
// reaches it.
TEST(UniRefinement, MiddleRefinementRecoversLargeShiftOnTheUnitLattice) {
  UniRefinement refine(8, 7, 2, Lattice::Middle(), false);
  const double a = 61.3, b = 50.6;
  const Refined r =
      RefineWithHandSetAttention(refine, Lattice::Middle(), 16, 16, a, b, 4.0, {75.0f, 41.0f});
  // Snapped to the nearest unit anchor 8 i + 4.5.
  EXPECT_NEAR(r.centre[0][0][0].item<float>(), 76.5f, 1e-5);
  EXPECT_NEAR(r.centre[0][0][1].item<float>(), 44.5f, 1e-5);
  EXPECT_NEAR(r.P_t[0][0][0].item<float>(), a, 0.3);
  EXPECT_NEAR(r.P_t[0][0][1].item<float>(), b, 0.3);
  EXPECT_FALSE(r.conf.defined());
}

// The peak soft-argmax: a heat map with two modes (0.55 at the peak cell, 0.45 three cells
// away) puts the whole-window soft-argmax between them, the peak-radius one on the peak's
// side; weights near the peak refine it below a cell; radius 0 is the plain soft-argmax.
TEST(WindowSoftArgmax, FollowsThePeakNotTheSecondMode) {
  const Lattice fine = Lattice::Fine();
  const auto offsets = fine.WindowOffsets(7, torch::TensorOptions().dtype(torch::kFloat));
  const auto cell = [](int x, int y) { return (y + 3) * 7 + (x + 3); };  // offset in cells
  auto w = torch::zeros({1, 2, 49});
  w[0][0][cell(1, 0)] = 0.55f;   // peak at (+2 px, 0)
  w[0][0][cell(-2, 0)] = 0.45f;  // second mode at (-4 px, 0)
  w[0][1][cell(0, 1)] = 0.6f;    // peak at (0, +2 px) with a neighbour at (0, 0)
  w[0][1][cell(0, 0)] = 0.2f;
  w[0][1][cell(3, -3)] = 0.2f;  // and a far corner
  const auto whole = WindowSoftArgmax(w, offsets, fine.stride, 0);
  EXPECT_TRUE(torch::allclose(whole, torch::matmul(w, offsets)));
  EXPECT_NEAR(whole[0][0][0].item<float>(), 0.55f * 2 - 0.45f * 4, 1e-5);  // -0.7: between
  const auto peak = WindowSoftArgmax(w, offsets, fine.stride, 1);
  EXPECT_NEAR(peak[0][0][0].item<float>(), 2.0f, 1e-5);
  EXPECT_NEAR(peak[0][0][1].item<float>(), 0.0f, 1e-5);
  EXPECT_NEAR(peak[0][1][0].item<float>(), 0.0f, 1e-5);
  EXPECT_NEAR(peak[0][1][1].item<float>(), 2.0f * 0.6f / 0.8f, 1e-5);  // 1.5: sub-cell
  // The radius counts from the peak, not from the window's centre: radius 3 about the peak
  // one row below the centre still leaves out the corner four rows above it.
  EXPECT_NEAR(WindowSoftArgmax(w, offsets, fine.stride, 3)[0][1][1].item<float>(), 1.5f, 1e-5);
}

// The heat-map loss's target: a true target on a cell centre is that cell alone, one midway
// between two cells splits evenly, and anywhere inside the window the split sums to 1 with
// a soft-argmax exactly at the target (on both lattices); outside the window it loses mass.
TEST(WindowTargetDistribution, IsTheBilinearSplitOfTheTarget) {
  for (const Lattice lattice : {Lattice::Fine(), Lattice::Middle()}) {
    const int s = lattice.stride;
    const auto offsets = lattice.WindowOffsets(7, torch::TensorOptions().dtype(torch::kFloat));
    const auto cell = [](int x, int y) { return (y + 3) * 7 + (x + 3); };
    const auto on_cell = torch::tensor({{{1.0f * s, -2.0f * s}, {0.5f * s, 0.0f}}});
    const auto q = WindowTargetDistribution(on_cell, offsets, s);  // [1, 2, 49]
    EXPECT_NEAR(q[0][0][cell(1, -2)].item<float>(), 1.0f, 1e-6);
    EXPECT_NEAR(q[0][0].sum().item<float>(), 1.0f, 1e-6);
    EXPECT_NEAR(q[0][1][cell(0, 0)].item<float>(), 0.5f, 1e-6);
    EXPECT_NEAR(q[0][1][cell(1, 0)].item<float>(), 0.5f, 1e-6);
    torch::manual_seed(3);
    const auto inside = (torch::rand({2, 50, 2}) * 6 - 3) * s;  // within +-3 cells
    const auto split = WindowTargetDistribution(inside, offsets, s);
    EXPECT_TRUE(torch::allclose(split.sum(-1), torch::ones({2, 50}), 1e-5, 1e-5));
    EXPECT_TRUE(torch::allclose(WindowSoftArgmax(split, offsets, s, 0), inside, 1e-4, 1e-4));
    EXPECT_LE((split > 0).sum(-1).max().item<int64_t>(), 4);
    const auto outside = torch::tensor({{{3.5f * s, 0.0f}}});
    EXPECT_NEAR(WindowTargetDistribution(outside, offsets, s).sum().item<float>(), 0.5f, 1e-6);
  }
}

// The setting reaches both refinement paths (fused inference, batched autograd) in eval mode
// and never the training loss; the config refuses radii the window cannot hold.
TEST(WindowSoftArgmax, NetworkSettingReachesBothPaths) {
  torch::manual_seed(5);
  EtoConfig c = Tiny("full");
  UniRefinement refine(c);
  {
    torch::NoGradGuard ng;
    for (auto& p : refine->parameters()) p.uniform_(-1, 1);
  }
  const auto target = torch::randn({1, c.m3_dim, 12, 12});
  const auto query = torch::randn({1, 5, c.m3_dim});
  const auto P_t = torch::rand({1, 5, 2}) * 16 + 4;
  refine->SetPeakRadius(1);
  // Training mode: the whole window (the loss's soft-argmax), whatever the setting.
  const Refined training = refine(query, target, P_t);
  EXPECT_TRUE(torch::allclose(training.P_t,
                              training.centre + torch::matmul(training.weights, training.offsets),
                              1e-5, 1e-5));
  refine->eval();
  const Refined batched = refine(query, target, P_t);  // autograd on: the batched path
  ASSERT_TRUE(batched.P_t.requires_grad());
  torch::NoGradGuard ng;
  const Refined fused = refine(query, target, P_t);
  const auto expected = fused.centre + WindowSoftArgmax(fused.weights, fused.offsets, 2, 1);
  EXPECT_FALSE(torch::allclose(fused.P_t, training.P_t, 1e-3, 1e-3));
  EXPECT_TRUE(torch::allclose(fused.P_t, expected, 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(batched.P_t, expected, 1e-4, 1e-4));
  c.peak_radius = 4;  // a 7 x 7 window has 3 cells each side
  EXPECT_THROW(c.Check(), InvalidInput);
  EtoNetwork net(Tiny("full"));
  EXPECT_THROW(net->SetPeakRadius(4), InvalidInput);
  EXPECT_EQ(net->config().peak_radius, 0);  // a refused setting leaves the network as it was
  net->SetPeakRadius(2);
  EXPECT_EQ(ConfigFromJson(ToJson(net->config())).peak_radius, 2);
}

TEST(EtoConfig, FilesWithoutLaterKeysLoadAsTheOlderNetwork) {
  nlohmann::json j = ToJson(Tiny("full"));
  j.erase("mid_window");
  j.erase("seg_verify");
  j.erase("peak_radius");
  const EtoConfig c = ConfigFromJson(j);
  EXPECT_EQ(c.mid_window, 0);
  EXPECT_FALSE(c.seg_verify);
  EXPECT_EQ(c.peak_radius, 0);
  EXPECT_EQ(c.VariantName(), "full");
  EtoConfig m2 = Tiny("full-m2");
  EXPECT_EQ(m2.mid_window, 7);
  m2.refinement = RefinementKind::kBasic;
  EXPECT_THROW(m2.Check(), InvalidInput);
}

class WeightsTest : public ::testing::Test {
 protected:
  std::string dir_ = eto::testing::ScratchDir();
};

TEST_F(WeightsTest, RoundTripReproducesOutputsExactly) {
  torch::manual_seed(3);
  EtoNetwork net(Tiny("full"));
  net->eval();
  const std::string path = dir_ + "/m.etow";
  SaveWeights(path, net, {{"note", "test"}});
  nlohmann::json meta;
  EtoNetwork loaded = LoadWeights(path, &meta);
  loaded->eval();
  EXPECT_EQ(meta["note"], "test");
  EXPECT_EQ(ToJson(ReadWeightsConfig(path)), ToJson(net->config()));
  const auto a = torch::randn({1, 3, 64, 96}), b = torch::randn({1, 3, 64, 96});
  torch::NoGradGuard ng;
  const auto o1 = net->forward(a, b, {64, 96}, {64, 96});
  const auto o2 = loaded->forward(a, b, {64, 96}, {64, 96});
  EXPECT_TRUE(torch::equal(o1.P_t, o2.P_t));
  EXPECT_TRUE(torch::equal(o1.fine_conf, o2.fine_conf));
  // Folding BatchNorm changes nothing but rounding.
  FuseForInference(*loaded);
  const auto o3 = loaded->forward(a, b, {64, 96}, {64, 96});
  EXPECT_TRUE(torch::allclose(o1.P_t, o3.P_t, 1e-3, 1e-3));
}

// A fine-tuning run can start a larger variant from a smaller model's file: the file's
// tensors are copied, the new module's are reported; the reverse is refused.
TEST_F(WeightsTest, InitFromWeightsFillsALargerVariant) {
  torch::manual_seed(5);
  EtoNetwork small(Tiny("full"));
  const std::string path = dir_ + "/full.etow";
  SaveWeights(path, small);
  EtoNetwork larger(Tiny("full-m2"));
  const auto fresh = InitFromWeights(path, larger);
  ASSERT_FALSE(fresh.empty());
  for (const auto& name : fresh) EXPECT_EQ(name.rfind("refine_mid.", 0), 0u) << name;
  const auto params = larger->named_parameters();
  for (const auto& p : small->named_parameters())
    EXPECT_TRUE(torch::equal(p.value(), params[p.key()])) << p.key();
  const std::string bigger = dir_ + "/m2.etow";
  SaveWeights(bigger, larger);
  EtoNetwork again(Tiny("full"));
  try {
    InitFromWeights(bigger, again);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("unexpected tensor 'refine_mid."), std::string::npos)
        << e.what();
  }
}

TEST_F(WeightsTest, MismatchesAndCorruptionAreReportedClearly) {
  EtoNetwork net(Tiny("full"));
  const std::string path = dir_ + "/m.etow";
  SaveWeights(path, net);
  EtoConfig other = Tiny("full");
  other.d_model = 64;
  EtoNetwork wrong(other);
  try {
    LoadWeightsInto(path, wrong);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("another network config"), std::string::npos) << e.what();
  }
  // A file whose config says one thing and whose tensors another.
  std::string bytes = ReadFile(path, "w");
  const std::string key = "\"m3_dim\":8";
  ASSERT_NE(bytes.find(key), std::string::npos);
  std::string edited = bytes;
  edited.replace(edited.find(key), key.size(), "\"m3_dim\":4");
  WriteFileAtomic(dir_ + "/shapes.etow", edited);
  try {
    LoadWeights(dir_ + "/shapes.etow");
    FAIL();
  } catch (const InvalidInput& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("has shape [8"), std::string::npos) << msg;
    EXPECT_NE(msg.find("the network expects [4"), std::string::npos) << msg;
  }
  WriteFileAtomic(dir_ + "/trunc.etow", bytes.substr(0, bytes.size() / 2));
  EXPECT_THROW(LoadWeights(dir_ + "/trunc.etow"), InvalidInput);
  WriteFileAtomic(dir_ + "/junk.etow", "definitely not weights");
  EXPECT_THROW(LoadWeights(dir_ + "/junk.etow"), InvalidInput);
  EXPECT_THROW(LoadWeights(dir_ + "/missing.etow"), InvalidInput);
  std::string version = bytes;
  version[8] = 9;
  WriteFileAtomic(dir_ + "/version.etow", version);
  try {
    LoadWeights(dir_ + "/version.etow");
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("format version 9"), std::string::npos) << e.what();
  }
  // One flipped bit in the tensor data: caught by the checksum, not loaded as another model.
  std::string flipped = bytes;
  flipped[flipped.size() - 100] ^= 4;
  WriteFileAtomic(dir_ + "/flipped.etow", flipped);
  try {
    LoadWeights(dir_ + "/flipped.etow");
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("checksum"), std::string::npos) << e.what();
  }
}

// Mutated weight files (mostly in the header, where sizes and the config live): each loads
// or fails with InvalidInput; none crashes, hangs or allocates without bound.
TEST_F(WeightsTest, SurvivesMutatedFiles) {
  torch::manual_seed(4);
  EtoNetwork net(Tiny("full"));
  const std::string path = dir_ + "/m.etow";
  SaveWeights(path, net);
  const std::string bytes = ReadFile(path, "w");
  uint64_t header = 0;
  std::memcpy(&header, bytes.data() + 12, 8);
  std::mt19937 rng(11);
  int loaded = 0, rejected = 0;
  for (int i = 0; i < 1500; ++i) {
    WriteFileAtomic(dir_ + "/f.etow", eto::testing::Mutate(bytes, rng, 20 + header));
    try {
      LoadWeights(dir_ + "/f.etow");
      ++loaded;
    } catch (const InvalidInput& e) {
      ASSERT_NE(std::string(e.what()).find("f.etow"), std::string::npos) << e.what();
      ++rejected;
    }
  }
  EXPECT_GT(rejected, 1000);
  EXPECT_GE(loaded, 0);  // header edits that keep it valid (e.g. the meta) may load
}

// A tiny network in eval mode that keeps every candidate (thresholds 0).
EtoNetwork KeepAllNetwork(uint64_t seed) {
  torch::manual_seed(seed);
  EtoConfig c = Tiny("full");
  c.coarse_threshold = 0.f;
  c.fine_threshold = 0.f;
  EtoNetwork net(c);
  net->eval();
  return net;
}

TEST(MatchWithNetwork, KeepsPixelConventionForOddSizesAndIsDeterministic) {
  EtoNetwork net = KeepAllNetwork(5);
  const cv::Mat a = eto::testing::MakeTexturedImage({100, 70}, 1);
  const cv::Mat b = eto::testing::MakeTexturedImage({90, 81}, 2);
  const PatchAlignmentOptions align;
  const Matches m1 = MatchWithNetwork(net, a, b, torch::kCPU, false, &align);
  const Matches m2 = MatchWithNetwork(net, a, b, torch::kCPU, false, &align);
  ASSERT_GT(m1.size(), 0u);
  ASSERT_EQ(m1.size(), m2.size());
  for (size_t i = 0; i < m1.size(); ++i) {
    EXPECT_EQ(m1.keypoints1[i], m2.keypoints1[i]);
    const cv::Point2f p = m1.keypoints0[i], q = m1.keypoints1[i];
    // Source keypoints are unit anchors (8 c + 4.5) inside the real (unpadded) image.
    EXPECT_FLOAT_EQ(std::fmod(p.x - 4.5f, 8.f), 0.f);
    EXPECT_FLOAT_EQ(std::fmod(p.y - 4.5f, 8.f), 0.f);
    EXPECT_LE(p.x, 100 - 0.5f);
    EXPECT_LE(p.y, 70 - 0.5f);
    EXPECT_GE(q.x, -0.5f);
    EXPECT_LE(q.x, 90 - 0.5f);
    EXPECT_LE(q.y, 81 - 0.5f);
  }
  // 12 x 9 anchors lie inside 100 x 70 (column 12 would be at x = 100.5, row 9 at y = 76.5).
  EXPECT_LE(m1.size(), 12u * 9u);
}

TEST(ImageToTensor, NormalisesRgbAndGray) {
  cv::Mat bgr(2, 2, CV_8UC3, cv::Scalar(0, 0, 255));  // pure red in BGR
  const auto t = ImageToTensor(bgr, 3, torch::kCPU);
  EXPECT_EQ(t.sizes(), (torch::IntArrayRef{1, 3, 2, 2}));
  EXPECT_NEAR(t[0][0][0][0].item<float>(), (1.0 - 0.485) / 0.229, 1e-5);  // R channel first
  EXPECT_NEAR(t[0][2][0][0].item<float>(), (0.0 - 0.406) / 0.225, 1e-5);
  const auto g = ImageToTensor(cv::Mat(2, 2, CV_8U, cv::Scalar(255)), 1, torch::kCPU);
  EXPECT_NEAR(g[0][0][1][1].item<float>(), (1.0 - 0.45) / 0.225, 1e-5);
}

// The one-pass conversion equals the torch ops it replaces (channels to float, / 255,
// NormaliseImages) bit for bit, for each kind of input and both channel counts.
TEST(ImageToTensor, OnePassEqualsTheComposedOps) {
  const cv::Mat bgr = eto::testing::MakeTexturedImage({37, 23}, 3);
  cv::Mat gray, bgra, wide;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  cv::cvtColor(bgr, bgra, cv::COLOR_BGR2BGRA);
  bgr.convertTo(wide, CV_16U, 257.0);
  const cv::Mat roi = eto::testing::MakeTexturedImage({60, 40}, 4)(cv::Rect(5, 7, 37, 23));
  const cv::Mat bgr_before = bgr.clone();
  for (int channels : {1, 3}) {
    for (const cv::Mat& image : {bgr, gray, bgra, wide, roi}) {
      const auto reference = NormaliseImages(
          ImageToChannels(image, channels).to(torch::kFloat).div_(255.0).unsqueeze(0));
      EXPECT_TRUE(torch::equal(ImageToTensor(image, channels, torch::kCPU), reference))
          << channels << " channels from " << image.channels() << " of depth " << image.depth();
    }
    const auto both = ImagesToTensor({bgr, gray}, channels, torch::kCPU);
    EXPECT_TRUE(torch::equal(both, torch::cat({ImageToTensor(bgr, channels, torch::kCPU),
                                               ImageToTensor(gray, channels, torch::kCPU)})));
  }
  EXPECT_THROW(ImagesToTensor({bgr, roi(cv::Rect(0, 0, 10, 10))}, 3, torch::kCPU), std::exception);
  EXPECT_EQ(cv::norm(bgr, bgr_before, cv::NORM_INF), 0);  // the caller's pixels are left alone
}

// Batch matching caches each image's backbone features: matching from them must equal the
// one-call forward (which runs both images through the backbone as one batch).
// With SetBf16 the fused network's backbone runs in bf16 (torch's autocast; the fp32 kernels
// stand aside), and its features come back in fp32, rounded like bf16's 8 bits: not the fp32
// features, but near them.
TEST(EtoNetwork, Bf16RunsTheFusedBackboneInBf16) {
  EtoNetwork net = KeepAllNetwork(9);
  FuseForInference(*net);
  torch::InferenceMode guard;
  const auto image = ImageToTensor(eto::testing::MakeTexturedImage({96, 64}, 3),
                                   net->config().in_channels, torch::kCPU);
  const BackboneFeatures f32 = net->features(image);
  net->SetBf16(true);
  const BackboneFeatures bf16 = net->features(image);
  net->SetBf16(false);
  EXPECT_FALSE(at::autocast::is_cpu_enabled());  // the scope ends with the backbone
  EXPECT_EQ(bf16.f8.scalar_type(), torch::kFloat);
  EXPECT_FALSE(torch::allclose(bf16.f8, f32.f8, 1e-5, 1e-5));
  const double relative = ((bf16.f8 - f32.f8).norm() / f32.f8.norm()).item<double>();
  EXPECT_LT(relative, 0.1);
  EXPECT_TRUE(torch::equal(net->features(image).f8, f32.f8));  // fp32 again
}

TEST(EtoNetwork, ForwardFromCachedFeaturesEqualsForward) {
  EtoNetwork net = KeepAllNetwork(9);
  const EtoConfig& c = net->config();
  torch::InferenceMode guard;
  const auto a =
      ImageToTensor(eto::testing::MakeTexturedImage({96, 64}, 3), c.in_channels, torch::kCPU);
  const auto b =
      ImageToTensor(eto::testing::MakeTexturedImage({96, 64}, 4), c.in_channels, torch::kCPU);
  const NetworkOutput one = net->forward(a, b, {64, 90}, {60, 96});
  const NetworkOutput two =
      net->forward_features(net->features(a), net->features(b), {64, 90}, {60, 96});
  EXPECT_TRUE(torch::equal(one.keep, two.keep));
  EXPECT_TRUE(torch::allclose(one.P_t, two.P_t, 1e-4, 1e-4));
  EXPECT_TRUE(torch::allclose(one.coarse_conf, two.coarse_conf, 1e-5, 1e-5));

  // Fused for inference, with the decoder's terms of each image added (batch matching): the
  // same outputs, for a pair of one size (one batch) and of two sizes.
  FuseForInference(*net);
  const auto c2 =
      ImageToTensor(eto::testing::MakeTexturedImage({128, 64}, 5), c.in_channels, torch::kCPU);
  auto fa = net->features(a), fb = net->features(b), fc = net->features(c2);
  for (auto* f : {&fa, &fb, &fc}) {
    net->AddDecoderTerms(*f);
    EXPECT_EQ(f->decoder.defined(), DnnlAvailable());
  }
  for (const auto& [other, features, valid] :
       {std::tuple{b, fb, std::array<int64_t, 2>{60, 96}},
        std::tuple{c2, fc, std::array<int64_t, 2>{64, 128}}}) {
    const NetworkOutput ref = net->forward(a, other, {64, 90}, valid);
    const NetworkOutput terms = net->forward_features(fa, features, {64, 90}, valid);
    EXPECT_TRUE(torch::equal(ref.keep, terms.keep));
    EXPECT_TRUE(torch::allclose(ref.P_t, terms.P_t, 1e-4, 1e-4));
    EXPECT_TRUE(torch::allclose(ref.fine_conf, terms.fine_conf, 1e-4, 1e-4));
  }
}

// Inference's fast paths (oneDNN convolutions in place of BLAS products) compute what the
// training path's torch expressions do.
TEST(Layers, InferencePathsEqualTheTorchExpressions) {
  torch::manual_seed(3);
  const auto w = torch::randn({48, 32}), b = torch::randn({48});
  const auto x = torch::randn({2, 40, 64}).narrow(2, 10, 32);  // not contiguous
  torch::Tensor fast, fast_nobias;
  {
    torch::NoGradGuard ng;
    fast = Linear(x, w, b);
    fast_nobias = Linear(x, w);
  }
  EXPECT_EQ(fast.sizes(), (torch::IntArrayRef{2, 40, 48}));
  EXPECT_TRUE(torch::allclose(fast, torch::linear(x, w, b), 1e-4, 1e-4));
  EXPECT_TRUE(torch::allclose(fast_nobias, torch::linear(x, w), 1e-4, 1e-4));

  // Attention with padded keys in one of the two pairs; queries and keys of different counts.
  const auto q = torch::randn({2, 4, 30, 16}), k = torch::randn({2, 4, 20, 16}),
             v = torch::randn({2, 4, 20, 16});
  auto valid = torch::ones({2, 20}, torch::kBool);
  valid[1].narrow(0, 12, 8).fill_(false);
  const auto reference = SoftmaxAttention(q, k, v, valid);  // grad mode on: the torch path
  torch::Tensor attended, unmasked;
  {
    torch::NoGradGuard ng;
    attended = SoftmaxAttention(q, k, v, valid);
    unmasked = SoftmaxAttention(q, k, v);
  }
  EXPECT_EQ(attended.sizes(), reference.sizes());
  EXPECT_TRUE(torch::allclose(attended, reference, 1e-4, 1e-5));
  // The heads' views of token rows, as the transformer passes them (strided, not contiguous).
  const auto rows_q = torch::randn({2, 30, 64}), rows_kv = torch::randn({2, 20, 64});
  const auto split_reference =
      SoftmaxAttention(SplitHeads(rows_q, 4), SplitHeads(rows_kv, 4), SplitHeads(rows_kv, 4));
  {
    torch::NoGradGuard ng;
    const auto split =
        SoftmaxAttention(SplitHeads(rows_q, 4), SplitHeads(rows_kv, 4), SplitHeads(rows_kv, 4));
    EXPECT_TRUE(torch::allclose(MergeHeads(split), MergeHeads(split_reference), 1e-4, 1e-5));
  }
  EXPECT_TRUE(torch::allclose(unmasked, SoftmaxAttention(q, k, v), 1e-4, 1e-5));
  // The padded keys carry no weight: changing them changes nothing.
  auto v_changed = v.clone();
  v_changed[1].narrow(1, 12, 8).fill_(100.f);
  torch::NoGradGuard ng;
  EXPECT_TRUE(torch::allclose(SoftmaxAttention(q, k, v_changed, valid), attended, 1e-5, 1e-6));
  EXPECT_FALSE(torch::allclose(SoftmaxAttention(q, k, v_changed), unmasked, 1e-3, 1e-3));
}

// oneDNN's product reads and writes strided views in place and scales the result.
TEST(Layers, DnnlMatmulEqualsTorchProduct) {
  if (!DnnlAvailable()) GTEST_SKIP() << "this build has no oneDNN";
  torch::manual_seed(4);
  const auto a = torch::randn({2, 40, 3, 16}).permute({0, 2, 1, 3});  // [2, 3, 40, 16], strided
  const auto b = torch::randn({2, 3, 24, 16}).transpose(-1, -2);      // [2, 3, 16, 24]
  for (int round = 0; round < 2; ++round) {  // compiles, then reuses the plan
    auto out = torch::empty({2, 40, 3, 24}).permute({0, 2, 1, 3});
    ASSERT_TRUE(DnnlMatmul(a, b, out, 0.25f));
    EXPECT_TRUE(torch::allclose(out, torch::matmul(a, b) * 0.25, 1e-4, 1e-5));
    auto contiguous = torch::empty({2, 3, 40, 24});
    ASSERT_TRUE(DnnlMatmul(a, b, contiguous));
    EXPECT_TRUE(torch::allclose(contiguous, torch::matmul(a, b), 1e-4, 1e-5));
  }
  EXPECT_FALSE(DnnlMatmul(a.to(torch::kDouble), b.to(torch::kDouble),
                          torch::empty({2, 3, 40, 24}, torch::kDouble)));
  EXPECT_THROW(DnnlMatmul(a, b.flatten(0, 1), torch::empty({2, 3, 40, 24})), Error);
}

// A fused linear layer (oneDNN in fp32 CPU inference) computes the layer, with the ReLU
// fused, for any row count; unfused it runs torch's layer again.
TEST(Layers, FusedLinearEqualsTheLayer) {
  torch::manual_seed(6);
  for (const bool bias : {true, false}) {
    torch::nn::Linear layer(torch::nn::LinearOptions(32, 48).bias(bias));
    FusedLinear fused(layer);
    fused.Fuse();
    torch::NoGradGuard ng;
    for (const int64_t rows : {5, 40, 300}) {  // below 16 rows torch's layer runs
      const auto x = torch::randn({2, rows, 40}).narrow(2, 4, 32);
      EXPECT_TRUE(torch::allclose(fused(x), layer(x), 1e-4, 1e-5));
      EXPECT_TRUE(torch::allclose(fused(x, /*relu=*/true), torch::relu(layer(x)), 1e-4, 1e-5));
      EXPECT_EQ(fused(x).sizes(), (torch::IntArrayRef{2, rows, 48}));
    }
    fused.Unfuse();
    const auto x = torch::randn({64, 32});
    EXPECT_TRUE(torch::equal(fused(x), layer(x)));
  }
}

// The oneDNN convolution (fp32 CPU inference) computes torch's convolution, with the bias,
// the residual sum and the ReLU fused, for any input layout, stride and padding.
TEST(Layers, DnnlConvEqualsTorchConvolution) {
  if (!DnnlAvailable()) GTEST_SKIP() << "this build has no oneDNN";
  torch::manual_seed(5);
  torch::NoGradGuard ng;
  for (const int64_t k : {1, 3, 7}) {
    const auto w = torch::randn({24, 16, k, k}) * 0.1, b = torch::randn({24});
    const DnnlConv conv(w, b);
    // Twice per shape: the first call compiles the shape's primitive, the second reuses it.
    const auto run = [&conv](const torch::Tensor& x, int64_t stride, int64_t padding, bool relu,
                             const torch::Tensor& residual = {}) {
      const auto first = conv.Run(x, stride, padding, relu, residual);
      const auto second = conv.Run(x, stride, padding, relu, residual);
      EXPECT_TRUE(torch::equal(first, second));
      return second;
    };
    for (const int64_t stride : {1, 2, 4}) {
      const auto x = torch::randn({2, 16, 37, 30});
      for (const auto& input : {x, x.contiguous(torch::MemoryFormat::ChannelsLast)}) {
        const auto y = run(input, stride, k / 2, /*relu=*/false);
        const auto expected = torch::conv2d(x, w, b, stride, k / 2);
        ASSERT_EQ(y.sizes(), expected.sizes()) << k << " " << stride;
        EXPECT_TRUE(y.is_contiguous(torch::MemoryFormat::ChannelsLast));
        EXPECT_TRUE(torch::allclose(y, expected, 1e-4, 1e-4)) << k << " " << stride;
        EXPECT_TRUE(torch::allclose(run(input, stride, 0, true),
                                    torch::relu(torch::conv2d(x, w, b, stride, at::IntArrayRef{0})),
                                    1e-4, 1e-4));
        const auto residual = torch::randn_like(expected);
        EXPECT_TRUE(torch::allclose(run(input, stride, k / 2, true, residual),
                                    torch::relu(expected + residual), 1e-4, 1e-4));
      }
    }
  }
  // More shapes than a layer keeps plans for: the oldest are evicted, every result stays right.
  const auto w = torch::randn({8, 16, 3, 3}) * 0.1, b = torch::randn({8});
  const DnnlConv conv(w, b);
  for (int64_t side = 8; side < 20; ++side) {
    const auto x = torch::randn({1, 16, side, 9});
    EXPECT_TRUE(torch::allclose(conv.Run(x, 1, 1, false), torch::conv2d(x, w, b, 1, 1), 1e-4, 1e-4))
        << side;
  }
  // A plan per thread count (oneDNN fixes a primitive's threads when it is made): the same
  // layer at one and at two threads gives the same result.
  {
    const int threads = at::get_num_threads();
    const auto x = torch::randn({1, 16, 21, 17});
    at::set_num_threads(1);
    const auto one = conv.Run(x, 1, 1, true);
    at::set_num_threads(2);
    const auto two = conv.Run(x, 1, 1, true);
    at::set_num_threads(threads);
    EXPECT_TRUE(torch::allclose(one, two, 1e-5, 1e-6));
  }
  // A fused ConvBn runs through it and equals the unfused layer; so does a residual block's
  // last conv with the sum and the ReLU.
  ConvBn layer(16, 24, 3, 1, true), last(16, 24, 3, 1, false);
  layer->eval();
  last->eval();
  const auto x = torch::randn({1, 16, 20, 24});
  const auto residual = torch::randn({1, 24, 20, 24});
  const auto unfused = layer(x), unfused_sum = last->AddRelu(x, residual);
  layer->Fuse();
  last->Fuse();
  for (int call = 0; call < 2; ++call) {
    EXPECT_TRUE(torch::allclose(layer(x), unfused, 1e-4, 1e-5));
    EXPECT_TRUE(torch::allclose(last->AddRelu(x, residual), unfused_sum, 1e-4, 1e-5));
  }
}

// Masks that hide nothing are left out, and one image's padding is still masked when the
// other has none.
TEST(CoarseTransformer, AnUndefinedMaskIsEveryKeyValid) {
  torch::manual_seed(4);
  CoarseTransformer t(32, 2, 2, false);
  t->eval();
  torch::NoGradGuard ng;
  const auto x0 = torch::randn({1, 12, 32}), x1 = torch::randn({1, 12, 32});
  const auto all = torch::ones({1, 12}, torch::kBool);
  auto some = all.clone();
  some.narrow(1, 8, 4).fill_(false);
  const std::array<int64_t, 2> grid{3, 4};
  const torch::Tensor none;
  const auto [a0, a1] = t->forward(x0, x1, grid, grid, all, all);
  const auto [b0, b1] = t->forward(x0, x1, grid, grid, none, none);
  EXPECT_TRUE(torch::allclose(a0, b0, 1e-5, 1e-6) && torch::allclose(a1, b1, 1e-5, 1e-6));
  const auto [c0, c1] = t->forward(x0, x1, grid, grid, some, all);
  const auto [d0, d1] = t->forward(x0, x1, grid, grid, some, none);
  EXPECT_TRUE(torch::allclose(c0, d0, 1e-5, 1e-6) && torch::allclose(c1, d1, 1e-5, 1e-6));
  EXPECT_FALSE(torch::allclose(c1, b1, 1e-3, 1e-3));  // image 0's padding was hidden
}

}  // namespace
}  // namespace eto::model
