// Losses are minimal at the ground truth and fall under gradient steps; training resumes
// exactly; recipes are checked; checkpoints export to weights files.
#include <gtest/gtest.h>

#include <cstdlib>

#include <opencv2/imgcodecs.hpp>

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <sstream>
#include <filesystem>
#include <numeric>

#include "eto/model/hypothesis_geometry.h"
#include "eto/model/image_tensor.h"
#include "eto/model/weights.h"
#include "eto/testing/scene.h"
#include "eto/testing/scratch.h"
#include "eto/train/losses.h"
#include "eto/train/trainer.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto::train {
namespace {

std::string PhotoFolder() {
  static const std::string dir = [] {
    const std::string d = testing::ScratchDir();
    for (int i = 0; i < 8; ++i)
      cv::imwrite(d + "/p" + std::to_string(i) + ".png",
                  testing::MakeTexturedImage({160, 128}, 60 + i));
    return d;
  }();
  return dir;
}

TrainConfig TinyRecipe() {
  TrainConfig c;
  c.preset = "tiny";
  c.photos = PhotoFolder();
  c.validation_every = 4;
  c.cache_side = 128;
  c.pairs.width = 64;
  c.pairs.height = 64;
  c.batch_size = 2;
  c.steps = 6;
  c.warmup_steps = 2;
  c.validation_pairs = 2;
  c.validate_every = 1000;
  c.checkpoint_every = 1000;
  c.log_every = 1;
  c.stage = "end2end";
  return c;
}

struct Fixture {
  model::EtoNetwork net{nullptr};
  data::PairBatch batch;
  std::array<int64_t, 2> size{64, 64};
  explicit Fixture(const std::string& variant = "full") {
    torch::manual_seed(0);
    model::EtoConfig c = model::EtoConfig::Preset("tiny");
    c.ApplyVariant(variant);
    net = model::EtoNetwork(c);
    const data::PhotoCollection photos(PhotoFolder(), 3, 128, 4);
    data::PairOptions o;
    o.width = o.height = 64;
    o.homography.scale_min = 0.8;
    o.homography.scale_max = 1.25;
    o.homography.rotation_deg = 15;
    batch = data::MakePairs(photos, false, {0, 1}, 11, o);
  }
  data::HomographyGroundTruth Gt() const { return {batch.H, size}; }
  model::NetworkOutput Forward() {
    return net->forward(model::NormaliseImages(batch.image0), model::NormaliseImages(batch.image1),
                        size, size);
  }
};

// Plants the ground truth in `out`: every hypothesis is the true H, the target distribution
// peaks at the true cell (returned), the confidences are certain, the refinement lands on the
// truth.
torch::Tensor PlantTruth(const Fixture& f, model::NetworkOutput& out) {
  const int64_t B = 2, N0 = out.hypotheses.c_s.size(1);
  out.hypotheses.H = f.batch.H.unsqueeze(1).expand({B, N0, 3, 3});
  const auto gt = geometry::ApplyHomographies(f.batch.H, out.hypotheses.c_s);
  const auto col = torch::floor((gt.select(-1, 0) + 0.5) / 32).clamp(0, 1);
  const auto row = torch::floor((gt.select(-1, 1) + 0.5) / 32).clamp(0, 1);
  const auto index = (row * 2 + col).to(torch::kLong);
  out.hypotheses.logits =
      torch::full_like(out.hypotheses.logits, -50.0).scatter(2, index.unsqueeze(-1), 50.0);
  out.hypotheses.best = index;
  const auto inside = (gt.select(-1, 0) >= -0.5) & (gt.select(-1, 0) <= 63.5) &
                      (gt.select(-1, 1) >= -0.5) & (gt.select(-1, 1) <= 63.5);
  out.hypotheses.conf = inside.to(torch::kFloat);
  const auto gt_units = geometry::ApplyHomographies(f.batch.H, out.segmented.P_s);
  out.refined.P_t = gt_units;
  out.refined.centre = model::SnapToFineCell(gt_units);
  out.refined.conf = torch::ones_like(out.refined.conf);
  return index;
}

TEST(Losses, MinimalAtGroundTruth) {
  Fixture f;
  f.net->train();
  model::NetworkOutput out = f.Forward();
  const LossOptions o;
  const auto& cfg = f.net->config();
  const LossTerms before = ComputeLosses(out, f.Gt(), f.size, cfg, Stage::kEndToEnd, o);
  const torch::Tensor index = PlantTruth(f, out);
  const LossTerms at_gt = ComputeLosses(out, f.Gt(), f.size, cfg, Stage::kEndToEnd, o);
  for (const char* part : {"classify", "position", "confidence", "refine_position"})
    EXPECT_LT(at_gt.parts.at(part), 1e-3) << part;
  EXPECT_NEAR(at_gt.metrics.at("cell_exact"), 1.0, 1e-6);
  EXPECT_NEAR(at_gt.metrics.at("seg_pick_err_px"), 0.0, 1e-3);  // every candidate is right
  // The best candidate is never worse than the picked or the own one.
  EXPECT_LE(before.metrics.at("seg_best_err_px"), before.metrics.at("seg_pick_err_px"));
  EXPECT_LE(before.metrics.at("seg_best_err_px"), before.metrics.at("seg_own_err_px"));
  EXPECT_GT(before.metrics.at("seg_own_err_px"), 0.0);
  EXPECT_GT(before.total.item<double>(), 100 * at_gt.total.item<double>());

  // Moving away from the truth raises each term.
  model::NetworkOutput moved = out;
  moved.hypotheses.H = out.hypotheses.H.clone();
  moved.hypotheses.H.select(-1, 2).narrow(-1, 0, 1).add_(3.0);  // every H shifted 3 px in x
  moved.refined.P_t = out.refined.P_t + 1.0;
  const LossTerms off = ComputeLosses(moved, f.Gt(), f.size, cfg, Stage::kEndToEnd, o);
  EXPECT_GT(off.parts.at("position"), 100 * at_gt.parts.at("position") + 1e-3);
  EXPECT_GT(off.parts.at("refine_position"), 100 * at_gt.parts.at("refine_position") + 1e-3);
  // With theta_1 = 0 and a wrong best cell, the cell is classified: NLL ~0 when the
  // distribution peaks at the true cell, large when it is flat.
  LossOptions strict = o;
  strict.theta1_cells = 0;
  moved = out;
  moved.hypotheses.best = (index + 1) % 4;
  EXPECT_LT(ComputeLosses(moved, f.Gt(), f.size, cfg, Stage::kCoarse, strict).parts.at("classify"),
            1e-3);
  moved.hypotheses.logits = torch::zeros_like(out.hypotheses.logits);
  EXPECT_GT(ComputeLosses(moved, f.Gt(), f.size, cfg, Stage::kCoarse, strict).parts.at("classify"),
            100.0);  // 100 x log(4)
}

// Truth known at some points only (sparse: data::GroundTruth::Complete false), here the left
// half of image 0.
class LeftHalfKnown final : public data::GroundTruth {
 public:
  explicit LeftHalfKnown(const data::GroundTruth& full) : full_(full) {}
  std::pair<torch::Tensor, torch::Tensor> Map(const torch::Tensor& p) const override {
    auto [q, valid] = full_.Map(p);
    return {q, valid & (p.select(-1, 0) < 32)};
  }
  bool Complete() const override { return false; }

 private:
  const data::GroundTruth& full_;
};

// Under sparse truth every term is still minimal at the planted truth, and a cell whose truth
// is unknown is no negative of the hypothesis confidence (dense truth would call it wrong);
// with sparse_confidence off the confidences do not train on sparse truth at all.
TEST(Losses, SparseTruthLabelsOnlyTheKnownCells) {
  Fixture f;
  f.net->train();
  model::NetworkOutput out = f.Forward();
  PlantTruth(f, out);
  const data::HomographyGroundTruth dense = f.Gt();
  const LeftHalfKnown sparse(dense);
  const auto terms = [&](const model::NetworkOutput& o, const data::GroundTruth& gt) {
    return ComputeLosses(o, gt, f.size, f.net->config(), Stage::kEndToEnd, LossOptions{});
  };
  const LossTerms at_gt = terms(out, sparse);
  for (const char* part : {"classify", "position", "confidence", "refine_position"})
    EXPECT_LT(at_gt.parts.at(part), 1e-3) << part;
  const auto right = out.hypotheses.c_s.select(-1, 0) >= 32;
  ASSERT_TRUE(right.any().item<bool>());
  model::NetworkOutput unsure = out;
  unsure.hypotheses.conf = out.hypotheses.conf.masked_fill(right, 0.0);
  EXPECT_LT(terms(unsure, sparse).parts.at("confidence"), 1e-3);
  EXPECT_GT(terms(unsure, dense).parts.at("confidence"), 1.0);
  unsure.hypotheses.conf = out.hypotheses.conf.masked_fill(~right, 0.0);  // wrong where known
  EXPECT_GT(terms(unsure, sparse).parts.at("confidence"), 1.0);
  // sparse_confidence off: sparse truth trains no confidence (a wrong one costs nothing there),
  // complete truth still does.
  LossOptions no_sparse_confidence;
  no_sparse_confidence.sparse_confidence = false;
  const auto without = [&](const data::GroundTruth& gt) {
    return ComputeLosses(unsure, gt, f.size, f.net->config(), Stage::kEndToEnd,
                         no_sparse_confidence);
  };
  EXPECT_EQ(without(sparse).parts.at("confidence"), 0.0);
  EXPECT_EQ(without(sparse).parts.count("refine_confidence"), 0u);
  EXPECT_GT(without(dense).parts.at("confidence"), 1.0);
  EXPECT_EQ(without(dense).parts.count("refine_confidence"), 1u);
  EXPECT_LT(without(sparse).parts.at("classify"), 1e-3);
  // Moving the refinement off the truth at known units still costs.
  model::NetworkOutput moved = out;
  moved.refined.P_t = out.refined.P_t + 1.0;
  EXPECT_GT(terms(moved, sparse).parts.at("refine_position"), 1e-2);
}

TEST(Losses, FallUnderGradientSteps) {
  for (const Stage stage : {Stage::kCoarse, Stage::kFine}) {
    Fixture f;
    f.net->train();
    torch::optim::Adam opt(f.net->parameters(), torch::optim::AdamOptions(3e-3));
    double first = 0, last = 0;
    for (int i = 0; i < 40; ++i) {
      LossTerms t = ComputeLosses(f.Forward(), f.Gt(), f.size, f.net->config(), stage, {});
      opt.zero_grad();
      t.total.backward();
      opt.step();
      (i == 0 ? first : last) = t.total.item<double>();
    }
    EXPECT_LT(last, 0.6 * first) << ToString(stage) << ": " << first << " -> " << last;
  }
}

// The LoFTR-architecture baseline trains too: its dual-softmax loss and the basic
// refinement's L_r fall under gradient steps.
TEST(Losses, Base8BasicFallsUnderGradientSteps) {
  for (const Stage stage : {Stage::kCoarse, Stage::kFine}) {
    Fixture f("base8-basic");
    f.net->train();
    torch::optim::Adam opt(f.net->parameters(), torch::optim::AdamOptions(3e-3));
    double first = 0, last = 0;
    LossTerms t;
    for (int i = 0; i < 40; ++i) {
      t = ComputeLosses(f.Forward(), f.Gt(), f.size, f.net->config(), stage, {});
      opt.zero_grad();
      t.total.backward();
      opt.step();
      (i == 0 ? first : last) = t.total.item<double>();
    }
    EXPECT_TRUE(t.parts.count(stage == Stage::kCoarse ? "classify" : "refine_position"));
    EXPECT_LT(last, 0.6 * first) << ToString(stage) << ": " << first << " -> " << last;
  }
}

// The middle refinement's L2 is in the fine stage and falls with the rest; the M3 window
// then sits where the middle refinement put it.
TEST(Losses, MiddleRefinementFallsUnderGradientSteps) {
  Fixture f("full-m2");
  f.net->train();
  torch::optim::Adam opt(f.net->parameters(), torch::optim::AdamOptions(3e-3));
  double first = 0, last = 0;
  for (int i = 0; i < 40; ++i) {
    const model::NetworkOutput out = f.Forward();
    ASSERT_TRUE(out.mid_refined.P_t.defined());
    EXPECT_TRUE(torch::allclose(out.refined.centre, model::SnapToFineCell(out.mid_refined.P_t)));
    LossTerms t = ComputeLosses(out, f.Gt(), f.size, f.net->config(), Stage::kFine, {});
    ASSERT_TRUE(t.parts.count("mid_position") && t.metrics.count("mid_fine_in_window"));
    opt.zero_grad();
    t.total.backward();
    opt.step();
    (i == 0 ? first : last) = t.parts.at("mid_position");
  }
  EXPECT_LT(last, 0.6 * first) << first << " -> " << last;
}

// The heat-map term (off by default): absent at weight 0, logged under both refinements'
// names when on, and at its minimum (the entropy of the target split) where the heat map is
// that split.
TEST(Losses, HeatmapTermIsTheCrossEntropyToTheTargetSplit) {
  Fixture f("full-m2");
  f.net->train();
  model::NetworkOutput out = f.Forward();
  const auto& cfg = f.net->config();
  EXPECT_FALSE(ComputeLosses(out, f.Gt(), f.size, cfg, Stage::kFine, {}).parts.count("heatmap"));
  LossOptions o;
  o.w_refine_heatmap = o.w_mid_heatmap = 10.0;
  // Plant the fine windows on the truth and the heat maps at its split.
  const auto gt = geometry::ApplyHomographies(f.batch.H, out.segmented.P_s);
  auto& r = out.refined;
  r.centre = model::SnapToFineCell(gt);
  const auto q = model::WindowTargetDistribution(gt - r.centre, r.offsets, r.stride);
  r.weights = q;
  const auto valid = std::get<1>(f.Gt().Map(out.segmented.P_s));
  ASSERT_GT(valid.sum().item<int64_t>(), 0);
  const LossTerms t = ComputeLosses(out, f.Gt(), f.size, cfg, Stage::kFine, o);
  ASSERT_TRUE(t.parts.count("mid_heatmap"));
  EXPECT_NEAR(t.metrics.at("heat_at_truth"), 1.0, 1e-5);
  const auto entropy = -(q * torch::log(q.clamp_min(1e-6))).sum(-1);
  const double floor = (entropy * valid).sum().item<double>() / valid.sum().item<double>();
  EXPECT_NEAR(t.parts.at("heatmap"), 10.0 * floor, 1e-3);
  // A heat map one cell off the truth costs more.
  r.weights = q.roll(1, -1);
  EXPECT_GT(ComputeLosses(out, f.Gt(), f.size, cfg, Stage::kFine, o).parts.at("heatmap"),
            10.0 * floor + 10.0);
}

// Under gradient steps on the heat-map term alone, a refinement learns to put its heat map's
// mass on the cells around the true target: random features, a query that is the target's
// own feature, the coarse estimate up to 4 px off.
TEST(Losses, HeatmapTermGathersTheMassAtTheTruth) {
  torch::manual_seed(7);
  const model::Lattice fine = model::Lattice::Fine();
  model::UniRefinement refine(16, 7, 2, fine, false);
  const int64_t n = 64, side = 16;  // a 32 x 32 px image
  const auto target = torch::randn({1, 16, side, side});
  const auto cells = torch::randint(3, side - 3, {1, n, 2}, torch::kLong);
  const auto truth = cells.to(torch::kFloat) * fine.stride + fine.origin;
  const auto flat = (cells.select(-1, 1) * side + cells.select(-1, 0)).view({-1});
  const auto query = target.view({16, side * side}).index_select(1, flat).t().unsqueeze(0);
  const auto P_t = truth + (torch::rand({1, n, 2}) * 8 - 4);
  torch::optim::Adam opt(refine->parameters(), torch::optim::AdamOptions(1e-2));
  double first_ce = 0, last_ce = 0, first_mass = 0, last_mass = 0;
  for (int i = 0; i < 60; ++i) {
    const model::Refined r = refine(query, target, P_t);
    const auto split = model::WindowTargetDistribution(truth - r.centre, r.offsets, r.stride);
    const auto ce = HeatmapCrossEntropy(r.weights, split).mean();
    const double mass = HeatMassAtTruth(r.weights, split).mean().item<double>();
    opt.zero_grad();
    ce.backward();
    opt.step();
    (i == 0 ? first_ce : last_ce) = ce.item<double>();
    (i == 0 ? first_mass : last_mass) = mass;
  }
  EXPECT_LT(last_ce, 0.5 * first_ce) << first_ce << " -> " << last_ce;
  EXPECT_LT(first_mass, 0.1);
  EXPECT_GT(last_mass, 0.6);
}

TEST(Trainer, ResumedRunEqualsUninterruptedRun) {
  TrainConfig c = TinyRecipe();
  c.pairs.foreground.probability = 0.5;  // two-layer pairs: their ground truth path too
  c.seg_verify = true;                   // and L_s through image 1's M2 features
  const std::string straight = testing::ScratchDir(), split = testing::ScratchDir();
  Train(c, straight, false, false);
  Train(c, split, false, false, 3);  // stops after 3 steps, with a checkpoint
  Train(c, split, true, false);      // resumes for the other 3
  model::EtoNetwork a = model::LoadWeights(straight + "/checkpoint/model.etow");
  model::EtoNetwork b = model::LoadWeights(split + "/checkpoint/model.etow");
  const auto pa = a->named_parameters(), pb = b->named_parameters();
  for (const auto& p : pa)
    EXPECT_TRUE(torch::allclose(p.value(), pb[p.key()], 1e-5, 1e-6)) << p.key();
  // The log of the split run has every step once.
  const std::string log = ReadFile(split + "/log.jsonl", "log");
  std::vector<int> logged;
  std::istringstream rows(log);
  for (std::string row; std::getline(rows, row);) {
    const nlohmann::json j = nlohmann::json::parse(row);
    if (j.contains("grad_norm")) logged.push_back(j["step"].get<int>());
  }
  EXPECT_EQ(logged, (std::vector<int>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(std::count(log.begin(), log.end(), '\n'), 7);  // 6 steps + 1 validation
  EXPECT_TRUE(std::filesystem::exists(straight + "/best.etow"));
  EXPECT_TRUE(a->config().seg_verify);  // the recipe's scoring reached the network
  // Export gives a loadable weights file.
  ExportCheckpoint(split, split + "/model.etow");
  EXPECT_NO_THROW(model::LoadWeights(split + "/model.etow"));
  EXPECT_THROW(Train(c, testing::ScratchDir(), true, false), InvalidInput);  // nothing to resume
}

// A fine stage can put a newer coarse stage under an older fine stage: `init_coarse` replaces
// the coarse part `init` brought, and the fine stage leaves it exactly as loaded.
TEST(Trainer, InitCoarseReplacesTheCoarsePartOfInit) {
  const std::string dir = testing::ScratchDir();
  model::EtoConfig mc = model::EtoConfig::Preset("tiny");
  torch::manual_seed(1);
  model::EtoNetwork fine_src(mc);
  torch::manual_seed(2);
  model::EtoNetwork coarse_src(mc);
  model::SaveWeights(dir + "/fine.etow", fine_src);
  model::SaveWeights(dir + "/coarse.etow", coarse_src);
  TrainConfig c = TinyRecipe();
  c.stage = "fine";
  c.steps = 2;
  c.init = dir + "/fine.etow";
  c.init_coarse = dir + "/coarse.etow";
  Train(c, dir + "/run", false, false);
  model::EtoNetwork out = model::LoadWeights(dir + "/run/checkpoint/model.etow");
  const auto from_coarse = coarse_src->named_parameters(), from_fine = fine_src->named_parameters();
  int coarse = 0, fine_moved = 0;
  for (const auto& p : out->named_parameters()) {
    const std::string& n = p.key();
    if (n.rfind("backbone.", 0) == 0 || n.rfind("transformer.", 0) == 0 ||
        n.rfind("hypothesis.", 0) == 0 || n.rfind("project.", 0) == 0) {
      EXPECT_TRUE(torch::equal(p.value(), from_coarse[n])) << n;
      ++coarse;
    } else {
      EXPECT_FALSE(torch::equal(p.value(), from_coarse[n])) << n;
      fine_moved += !torch::equal(p.value(), from_fine[n]);
    }
  }
  EXPECT_GT(coarse, 10);
  EXPECT_GT(fine_moved, 0);  // the fine modules came from `init` and trained
  // A coarse part of other shapes is refused with the tensor named.
  model::EtoConfig wider = mc;
  wider.d_model *= 2;
  wider.head_hidden *= 2;
  model::EtoNetwork other(wider);
  model::SaveWeights(dir + "/wider.etow", other);
  c.init_coarse = dir + "/wider.etow";
  try {
    Train(c, dir + "/run2", false, false);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("has shape"), std::string::npos) << e.what();
  }
}

// Trains TinyRecipe() for 2 steps from a saved random tiny network with `freeze`; returns the
// initial network (src) and the trained one.
static std::pair<model::EtoNetwork, model::EtoNetwork> TrainTwoStepsFrozen(
    const std::string& dir, const std::vector<std::string>& freeze, TrainConfig& c) {
  torch::manual_seed(1);
  model::EtoNetwork src(model::EtoConfig::Preset("tiny"));
  model::SaveWeights(dir + "/init.etow", src);
  c = TinyRecipe();
  c.steps = 2;
  c.init = dir + "/init.etow";
  c.freeze = freeze;
  Train(c, dir + "/run", false, false);
  return {src, model::LoadWeights(dir + "/run/checkpoint/model.etow")};
}

// `freeze` keeps the named modules exactly as loaded (BatchNorm statistics too) while the
// others train; a name the network lacks is refused with the modules listed.
TEST(Trainer, FreezeKeepsModulesAsLoaded) {
  const std::string dir = testing::ScratchDir();
  TrainConfig c;
  auto [src, out] = TrainTwoStepsFrozen(dir, {"segmentation", "decoder"}, c);
  const auto before = src->named_parameters(), buffers = src->named_buffers();
  int kept = 0, moved = 0;
  for (const auto& p : out->named_parameters()) {
    const bool frozen = p.key().rfind("segmentation.", 0) == 0 || p.key().rfind("decoder.", 0) == 0;
    if (frozen) EXPECT_TRUE(torch::equal(p.value(), before[p.key()])) << p.key();
    (frozen ? kept : moved) += frozen || !torch::equal(p.value(), before[p.key()]);
  }
  for (const auto& b : out->named_buffers())
    if (b.key().rfind("decoder.", 0) == 0)
      EXPECT_TRUE(torch::equal(b.value(), buffers[b.key()])) << b.key();
  EXPECT_GT(kept, 0);
  EXPECT_GT(moved, 10);  // end to end: everything else trained
  c.freeze = {"segmentaton"};
  try {
    Train(c, dir + "/run2", false, false);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("modules are: backbone"), std::string::npos) << e.what();
  }
}

TEST(Trainer, FreezeASubmoduleKeepsItAndTrainsItsSiblings) {
  // A dotted path freezes one module inside another: decoder.up8 (with its BatchNorm's running
  // statistics) stays as loaded while the rest of the decoder trains.
  const std::string dir = testing::ScratchDir();
  TrainConfig c;
  auto [src, out] = TrainTwoStepsFrozen(dir, {"decoder.up8"}, c);
  const auto params = src->named_parameters(), buffers = src->named_buffers();
  int kept = 0, sibling_moved = 0;
  for (const auto& p : out->named_parameters()) {
    if (p.key().rfind("decoder.up8.", 0) == 0) {
      EXPECT_TRUE(torch::equal(p.value(), params[p.key()])) << p.key();
      ++kept;
    } else if (p.key().rfind("decoder.up4.", 0) == 0) {
      sibling_moved += !torch::equal(p.value(), params[p.key()]);
    }
  }
  int kept_buffers = 0;
  for (const auto& b : out->named_buffers())
    if (b.key().rfind("decoder.up8.", 0) == 0 && b.value().is_floating_point()) {
      EXPECT_TRUE(torch::equal(b.value(), buffers[b.key()])) << b.key();
      ++kept_buffers;
    }
  EXPECT_GT(kept, 0);
  EXPECT_GT(kept_buffers, 0);  // BatchNorm running mean and variance
  EXPECT_GT(sibling_moved, 0);
  c.freeze = {"decoder.up9"};
  try {
    Train(c, dir + "/run2", false, false);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("'decoder.up9' is not a module"), std::string::npos)
        << e.what();
  }
}

TEST(Trainer, TwoProcessesOnLoopbackKeepIdenticalReplicas) {
  const std::string dir = testing::ScratchDir();
  TrainConfig c = TinyRecipe();
  c.steps = 3;
  WriteFileAtomic(dir + "/recipe.json", ToJson(c).dump());
  const int port = 20000 + static_cast<int>(::getpid() % 20000);
  FILE* procs[2];
  for (int r = 0; r < 2; ++r) {
    const std::string cmd = fmt::format(
        "{} --threads 1 train --config {}/recipe.json --out {}/rank{} -q --world-size 2 --rank {} "
        "--master-port {} 2>&1",
        ETO_CLI_PATH, dir, dir, r, r, port);
    procs[r] = ::popen(cmd.c_str(), "r");
    ASSERT_NE(procs[r], nullptr);
  }
  for (FILE* p : procs) {
    std::string output;
    char buf[512];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) output.append(buf, n);
    EXPECT_EQ(::pclose(p), 0) << output;
  }
  model::EtoNetwork a = model::LoadWeights(dir + "/rank0/checkpoint/model.etow");
  model::EtoNetwork b = model::LoadWeights(dir + "/rank1/checkpoint/model.etow");
  torch::manual_seed(c.seed);
  model::EtoConfig mc = model::EtoConfig::Preset("tiny");
  model::EtoNetwork init(mc);
  const auto pb = b->named_parameters(), p0 = init->named_parameters();
  bool moved = false;
  for (const auto& p : a->named_parameters()) {
    EXPECT_TRUE(torch::equal(p.value(), pb[p.key()])) << p.key();
    moved = moved || !torch::equal(p.value(), p0[p.key()]);
  }
  EXPECT_TRUE(moved);  // they trained, identically
}

TEST(Trainer, TrainsOnDepthPosePairsInScanNetMegaDepthAndColmapLayouts) {
  for (const auto layout : {testing::SceneLayout::kScanNet, testing::SceneLayout::kMegaDepth,
                            testing::SceneLayout::kColmap}) {
    const std::string root = testing::ScratchDir();
    testing::WriteTwoViewScene(root, "scene0000_00", layout);
    TrainConfig c = TinyRecipe();
    c.depth_layout = layout == testing::SceneLayout::kScanNet     ? "scannet"
                     : layout == testing::SceneLayout::kMegaDepth ? "megadepth"
                                                                  : "colmap";
    if (layout == testing::SceneLayout::kColmap) c.depth_views.probability = 0.5;
    c.depth_root = root;
    c.depth_pairs = root + "/pairs.txt";
    c.pairs.width = testing::kSceneWidth;
    c.pairs.height = testing::kSceneHeight;
    c.steps = 3;
    const std::string out = testing::ScratchDir();
    const TrainSummary s = Train(c, out, false, false);
    EXPECT_EQ(s.steps_done, 3) << c.depth_layout;
    EXPECT_TRUE(std::isfinite(s.last_loss)) << c.depth_layout;
    EXPECT_GT(s.last_loss, 0.0) << c.depth_layout;
  }
  TrainConfig bad = TinyRecipe();
  bad.depth_layout = "kitti";
  EXPECT_THROW(bad.Check(), InvalidInput);
}

TEST(Trainer, DepthShareSpreadsDepthStepsEvenly) {
  TrainConfig c = TinyRecipe();
  EXPECT_FALSE(IsDepthStep(c, 0));  // no depth pairs: homography pairs only
  c.depth_pairs = "pairs.txt";
  const auto count = [&](int steps) {
    int n = 0;
    for (int s = 0; s < steps; ++s) n += IsDepthStep(c, s);
    return n;
  };
  EXPECT_EQ(count(10), 10);  // share 1: every step, as before the share existed
  c.depth_share = 0.5;
  EXPECT_EQ(count(10), 5);
  EXPECT_NE(IsDepthStep(c, 0), IsDepthStep(c, 1));  // alternating
  c.depth_share = 0.3;
  EXPECT_EQ(count(100), 30);
  c.depth_share = 0;
  EXPECT_THROW(c.Check(), InvalidInput);
}

// depth_order "step" keeps the indices runs before the option had; "shuffled" visits every
// entry once per pass in a seeded order, a new one each pass, ranks taking disjoint entries.
TEST(TrainConfig, DepthOrder) {
  TrainConfig c = TinyRecipe();
  c.batch_size = 4;
  c.depth_share = 0.5;
  EXPECT_EQ(DepthBatchIndices(c, 7, 0, 1, 10), (std::vector<int64_t>{28, 29, 30, 31}));
  EXPECT_EQ(DepthBatchIndices(c, 7, 1, 2, 10), (std::vector<int64_t>{60, 61, 62, 63}));
  c.depth_order = "shuffled";
  const size_t n = 10;
  std::vector<int64_t> seen;
  for (int step = 1; step < 12; step += 2) {  // depth steps at share 0.5: 1, 3, 5, ...
    const auto idx = DepthBatchIndices(c, step, 0, 1, n);
    seen.insert(seen.end(), idx.begin(), idx.end());
  }
  ASSERT_EQ(seen.size(), 24u);
  std::vector<int64_t> pass0, pass1;
  for (size_t j = 0; j < 20; ++j) {
    EXPECT_EQ(seen[j] / 10, static_cast<int64_t>(j / 10)) << j;  // the pass, for the noise
    (j < 10 ? pass0 : pass1).push_back(seen[j] % 10);
  }
  EXPECT_NE(pass0, pass1);
  std::vector<int64_t> sorted0 = pass0, sorted1 = pass1, all(10);
  std::sort(sorted0.begin(), sorted0.end());
  std::sort(sorted1.begin(), sorted1.end());
  std::iota(all.begin(), all.end(), 0);
  EXPECT_EQ(sorted0, all);  // every entry once per pass
  EXPECT_EQ(sorted1, all);
  std::vector<int64_t> in_order = all;
  EXPECT_NE(pass0, in_order);
  EXPECT_EQ(DepthBatchIndices(c, 5, 0, 1, n), DepthBatchIndices(c, 5, 0, 1, n));  // resumable
  c.seed = 1;
  EXPECT_NE(DepthBatchIndices(c, 5, 0, 1, n),
            (std::vector<int64_t>{seen.begin() + 8, seen.begin() + 12}));
  c.seed = 0;
  // Two ranks together see one process's batches of twice the size.
  auto r0 = DepthBatchIndices(c, 1, 0, 2, n), r1 = DepthBatchIndices(c, 1, 1, 2, n);
  r0.insert(r0.end(), r1.begin(), r1.end());
  std::vector<int64_t> first8(seen.begin(), seen.begin() + 8);
  EXPECT_EQ(r0, first8);
  c.depth_order = "random";
  EXPECT_THROW(c.Check(), InvalidInput);
}

TEST(TrainConfig, RecipesAreCheckedAndRoundTrip) {
  const TrainConfig c = TinyRecipe();
  EXPECT_EQ(ToJson(TrainConfigFromJson(ToJson(c))), ToJson(c));
  EXPECT_THROW(TrainConfigFromJson({{"learning_rate", 1}}), InvalidInput);
  EXPECT_THROW(TrainConfigFromJson({{"homography", {{"scale", 2}}}}), InvalidInput);
  EXPECT_THROW(TrainConfigFromJson({{"stage", "warm"}}), InvalidInput);
  EXPECT_EQ(
      TrainConfigFromJson({{"foreground", {{"probability", 0.5}}}}).pairs.foreground.probability,
      0.5);
  EXPECT_THROW(TrainConfigFromJson({{"foreground", {{"probability", 2}}}}), InvalidInput);
  const TrainConfig rel = TrainConfigFromJson({{"photos", "photos"}}, "/data/recipes");
  EXPECT_EQ(rel.photos, "/data/recipes/photos");
  TrainConfig s = c;
  // Data roots come from the environment, never from paths fixed in the recipe.
  unsetenv("ETO_TEST_ROOT");
  try {
    TrainConfigFromJson({{"photos", "${ETO_TEST_ROOT}/train"}}, "/data/recipes");
    ADD_FAILURE() << "an unset variable must be refused";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("ETO_TEST_ROOT"), std::string::npos) << e.what();
  }
  setenv("ETO_TEST_ROOT", "/mnt/data", 1);
  EXPECT_EQ(TrainConfigFromJson({{"photos", "${ETO_TEST_ROOT}/train"}}, "/data/recipes").photos,
            "/mnt/data/train");
  setenv("ETO_TEST_ROOT", "rel", 1);  // relative to the working folder, as in the shell
  EXPECT_EQ(TrainConfigFromJson({{"photos", "${ETO_TEST_ROOT}/train"}}, "/data/recipes").photos,
            (std::filesystem::current_path() / "rel/train").string());
  unsetenv("ETO_TEST_ROOT");
  EXPECT_THROW(ExpandRecipeVariables("${ETO_TEST_ROOT"), InvalidInput);
  s.steps = 100;
  s.warmup_steps = 10;
  EXPECT_LT(LearningRate(s, 0), LearningRate(s, 9));
  EXPECT_NEAR(LearningRate(s, 10), s.lr, 1e-12);
  EXPECT_NEAR(LearningRate(s, 100), s.lr * s.min_lr_ratio, 1e-12);
}

}  // namespace
}  // namespace eto::train
