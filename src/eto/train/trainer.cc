#include "eto/train/trainer.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <random>
#include <sstream>

#include "eto/data/ground_truth.h"
#include "eto/model/image_tensor.h"
#include "eto/model/weights.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"
#include "eto/util/progress.h"
#ifdef ETO_WITH_OPENCV
#include "eto/data/depth_pairs.h"
#endif

namespace eto::train {

namespace fs = std::filesystem;

namespace {

// Parameters of the coarse part (frozen in the fine stage).
bool IsCoarse(const std::string& name) {
  for (const char* prefix : {"backbone.", "project.", "transformer.", "hypothesis."})
    if (name.rfind(prefix, 0) == 0) return true;
  return false;
}

// Puts the network in training mode, keeping frozen modules (and their BatchNorms) in eval,
// at any depth (a recipe may freeze decoder.up8 and train the rest of the decoder).
void SetTrainMode(model::EtoNetwork& net, const model::TensorFilter& frozen) {
  net->train();
  for (const auto& module : net->named_modules("", /*include_self=*/false))
    if (frozen(module.key() + ".")) module.value()->eval();
}

// The batch's indices into the photo pairs' stream (and the depth list's, in "step" order).
std::vector<int64_t> StepBatchIndices(const TrainConfig& c, int step, int rank, int world) {
  std::vector<int64_t> idx(c.batch_size);
  for (int k = 0; k < c.batch_size; ++k)
    idx[k] = (static_cast<int64_t>(step) * world + rank) * c.batch_size + k;
  return idx;
}

std::string OptimizerBytes(torch::optim::Optimizer& opt) {
  torch::serialize::OutputArchive archive;
  opt.save(archive);
  std::ostringstream out;
  archive.save_to(out);
  return out.str();
}

void LoadOptimizer(torch::optim::Optimizer& opt, const std::string& path) {
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path);
    opt.load(archive);
  } catch (const c10::Error& e) {
    throw InvalidInput(fmt::format("optimizer state '{}' is unreadable: {}", path,
                                   std::string(e.what()).substr(0, 200)));
  }
}

// Replaces dir/checkpoint by a freshly written one, never leaving no checkpoint behind.
void SaveCheckpoint(const std::string& dir, model::EtoNetwork& net, torch::optim::Optimizer& opt,
                    const nlohmann::json& state) {
  const fs::path tmp = fs::path(dir) / "checkpoint.tmp", cur = fs::path(dir) / "checkpoint",
                 old = fs::path(dir) / "checkpoint.old";
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp);
  model::SaveWeights((tmp / "model.etow").string(), net,
                     {{"trained", true}, {"step", state["step"]}});
  WriteFileAtomic((tmp / "optimizer.pt").string(), OptimizerBytes(opt));
  WriteFileAtomic((tmp / "state.json").string(), state.dump(2) + "\n");
  fs::remove_all(old, ec);
  if (fs::exists(cur)) fs::rename(cur, old);
  fs::rename(tmp, cur);
  fs::remove_all(old, ec);
}

// The checkpoint folder to resume from: checkpoint/, or checkpoint.old/ after a crash
// between the two renames of SaveCheckpoint.
std::string FindCheckpoint(const std::string& dir) {
  for (const char* name : {"checkpoint", "checkpoint.old"}) {
    const fs::path p = fs::path(dir) / name;
    if (fs::exists(p / "state.json")) return p.string();
  }
  return "";
}

// Keeps the log lines of steps <= `step` (a resumed run rewrites what came after).
void TruncateLog(const std::string& path, int step) {
  if (!fs::exists(path)) return;
  std::istringstream in(ReadFile(path, "training log"));
  std::string line, kept;
  while (std::getline(in, line)) {
    try {
      if (nlohmann::json::parse(line).value("step", 0) <= step) kept += line + "\n";
    } catch (const nlohmann::json::exception&) {
      // A line cut by a crash: drop it.
    }
  }
  WriteFileAtomic(path, kept);
}

// The figure validation improves: 3-px corner accuracy, then 1-px point accuracy.
[[maybe_unused]] double Score(const nlohmann::json& v) {
  return v.value("corner_acc_3", 0.0) * 1000.0 + v.value("point_acc_1px", 0.0);
}

}  // namespace

void TrainConfig::Check() const {
  model::EtoConfig c = model::EtoConfig::Preset(preset);
  c.ApplyVariant(variant);
  pairs.Check();
  loss.Check();
  ParseStage(stage);
  ETO_REQUIRE(batch_size >= 1 && steps >= 1, "batch_size and steps must be >= 1");
  ETO_REQUIRE(lr > 0 && weight_decay >= 0 && warmup_steps >= 0 && min_lr_ratio >= 0 &&
                  min_lr_ratio <= 1 && clip_grad >= 0,
              "learning-rate settings out of range");
  ETO_REQUIRE(
      log_every >= 1 && validate_every >= 1 && checkpoint_every >= 1 && validation_pairs >= 1,
      "log_every, validate_every, checkpoint_every and validation_pairs must be >= 1");
  ETO_REQUIRE(validation_every >= 2 && cache_side >= 32, "validation_every >= 2, cache_side >= 32");
#ifdef ETO_WITH_OPENCV
  const std::vector<std::string> layouts = data::DepthLayoutNames();
  ETO_REQUIRE(std::find(layouts.begin(), layouts.end(), depth_layout) != layouts.end(),
              "depth_layout must be {}, got '{}'", fmt::join(layouts, " or "), depth_layout);
#else
  ETO_REQUIRE(depth_pairs.empty(),
              "this torch-only build reads no depth pairs (they need OpenCV): train on them "
              "with the full build, or leave depth_pairs empty");
#endif
  ETO_REQUIRE(depth_share > 0 && depth_share <= 1, "depth_share must be in (0, 1], got {}",
              depth_share);
  ETO_REQUIRE(depth_order == "step" || depth_order == "shuffled",
              "depth_order must be step or shuffled, got '{}'", depth_order);
  depth_views.Check();
}

bool IsDepthStep(const TrainConfig& c, int step) {
  if (c.depth_pairs.empty()) return false;
  return std::floor((step + 1) * c.depth_share) > std::floor(step * c.depth_share);
}

std::vector<int64_t> DepthBatchIndices(const TrainConfig& c, int step, int rank, int world,
                                       size_t list_size) {
  ETO_REQUIRE(list_size > 0, "no depth pairs to load");
  if (c.depth_order == "step") return StepBatchIndices(c, step, rank, world);
  const auto n = static_cast<int64_t>(list_size);
  std::vector<int64_t> idx(c.batch_size);
  // The depth batches before this step: floor(step * share) (see IsDepthStep).
  const auto batch = static_cast<int64_t>(std::floor(step * c.depth_share));
  std::vector<int64_t> order;
  int64_t order_pass = -1;
  for (int k = 0; k < c.batch_size; ++k) {
    const int64_t j = (batch * world + rank) * c.batch_size + k;
    if (j / n != order_pass) {
      // Fisher-Yates with the generator's raw output (the same on every standard library).
      order_pass = j / n;
      order.resize(n);
      std::iota(order.begin(), order.end(), 0);
      std::mt19937_64 rng(c.seed * 0x9E3779B97F4A7C15ull +
                          0xD1B54A32D192ED03ull * (order_pass + 1));
      for (int64_t i = n - 1; i > 0; --i)
        std::swap(order[i], order[rng() % static_cast<uint64_t>(i + 1)]);
    }
    idx[k] = order_pass * n + order[j % n];
  }
  return idx;
}

}  // namespace eto::train

namespace eto::data {
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(HomographySamplerOptions, scale_min, scale_max, rotation_deg,
                                   perspective, translation, rotate90, min_overlap, overlap_either,
                                   tilt_max)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(PhotometricOptions, brightness, contrast, gamma, noise,
                                   blur_prob, blur_sigma)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(ForegroundOptions, probability, size_min, size_max, shift,
                                   rotation_deg, scale)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(ViewAugmentOptions, probability, rotation_deg, zoom_max)
}  // namespace eto::data

namespace eto::train {

NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(LossOptions, w_classify, w_position, w_confidence,
                                   w_segmentation, w_refine_position, w_refine_confidence,
                                   w_mid_position, w_refine_heatmap, w_mid_heatmap, theta1_cells,
                                   position_scale_px, refine_scale_px, mid_scale_px, trim,
                                   seg_positive_px, seg_negative_px, focal_gamma, fine_positive_px,
                                   sparse_confidence)

nlohmann::json ToJson(const TrainConfig& c) {
  return {{"preset", c.preset},
          {"variant", c.variant},
          {"init", c.init},
          {"init_coarse", c.init_coarse},
          {"seg_verify", c.seg_verify},
          {"photos", c.photos},
          {"validation_every", c.validation_every},
          {"cache_side", c.cache_side},
          {"width", c.pairs.width},
          {"height", c.pairs.height},
          {"homography", c.pairs.homography},
          {"photometric", c.pairs.photometric},
          {"foreground", c.pairs.foreground},
          {"depth_layout", c.depth_layout},
          {"depth_root", c.depth_root},
          {"depth_pairs", c.depth_pairs},
          {"depth_share", c.depth_share},
          {"depth_order", c.depth_order},
          {"depth_views", c.depth_views},
          {"stage", c.stage},
          {"freeze", c.freeze},
          {"batch_size", c.batch_size},
          {"steps", c.steps},
          {"lr", c.lr},
          {"weight_decay", c.weight_decay},
          {"warmup_steps", c.warmup_steps},
          {"min_lr_ratio", c.min_lr_ratio},
          {"clip_grad", c.clip_grad},
          {"loss", c.loss},
          {"log_every", c.log_every},
          {"validate_every", c.validate_every},
          {"validation_pairs", c.validation_pairs},
          {"checkpoint_every", c.checkpoint_every},
          {"seed", c.seed},
          {"device", c.device}};
}

namespace {

// Overwrites the fields of `target` present in `source`, rejecting unknown keys.
void Merge(nlohmann::json& target, const nlohmann::json& source, const std::string& where) {
  ETO_REQUIRE(source.is_object(), "recipe{}: expected an object", where);
  for (const auto& [key, value] : source.items()) {
    ETO_REQUIRE(target.contains(key), "recipe: unknown key '{}{}'",
                where.empty() ? "" : where + ".", key);
    if (target[key].is_object())
      Merge(target[key], value, where.empty() ? key : where + "." + key);
    else
      target[key] = value;
  }
}

}  // namespace

std::string ExpandRecipeVariables(const std::string& path) {
  std::string out;
  size_t i = 0;
  while (i < path.size()) {
    const size_t open = path.find("${", i);
    if (open == std::string::npos) {
      out += path.substr(i);
      break;
    }
    const size_t close = path.find('}', open);
    ETO_REQUIRE(close != std::string::npos, "recipe: path '{}' has '${{' without a closing '}}'",
                path);
    const std::string name = path.substr(open + 2, close - open - 2);
    const char* value = std::getenv(name.c_str());
    ETO_REQUIRE(value != nullptr && *value != '\0',
                "recipe: path '{}' uses ${{{}}}, which is not set: export {}=DIR ({})", path, name,
                name,
                name == "ETO_DATA"   ? "the data root holding train/, eval/ and posed/"
                : name == "ETO_RUNS" ? "the folder holding the training runs and generated rooms"
                                     : "a folder");
    out += path.substr(i, open - i);
    // A relative value is relative to the working folder, as it is in the shell.
    out += fs::absolute(value).lexically_normal().string();
    i = close + 1;
  }
  return out;
}

TrainConfig TrainConfigFromJson(const nlohmann::json& j, const std::string& base_dir) {
  nlohmann::json m = ToJson(TrainConfig{});
  Merge(m, j, "");
  TrainConfig c;
  try {
    m.at("preset").get_to(c.preset);
    m.at("variant").get_to(c.variant);
    m.at("init").get_to(c.init);
    m.at("init_coarse").get_to(c.init_coarse);
    m.at("seg_verify").get_to(c.seg_verify);
    m.at("photos").get_to(c.photos);
    m.at("validation_every").get_to(c.validation_every);
    m.at("cache_side").get_to(c.cache_side);
    m.at("width").get_to(c.pairs.width);
    m.at("height").get_to(c.pairs.height);
    m.at("homography").get_to(c.pairs.homography);
    m.at("photometric").get_to(c.pairs.photometric);
    m.at("foreground").get_to(c.pairs.foreground);
    m.at("depth_layout").get_to(c.depth_layout);
    m.at("depth_root").get_to(c.depth_root);
    m.at("depth_pairs").get_to(c.depth_pairs);
    m.at("depth_share").get_to(c.depth_share);
    m.at("depth_order").get_to(c.depth_order);
    m.at("depth_views").get_to(c.depth_views);
    m.at("freeze").get_to(c.freeze);
    m.at("stage").get_to(c.stage);
    m.at("batch_size").get_to(c.batch_size);
    m.at("steps").get_to(c.steps);
    m.at("lr").get_to(c.lr);
    m.at("weight_decay").get_to(c.weight_decay);
    m.at("warmup_steps").get_to(c.warmup_steps);
    m.at("min_lr_ratio").get_to(c.min_lr_ratio);
    m.at("clip_grad").get_to(c.clip_grad);
    m.at("loss").get_to(c.loss);
    m.at("log_every").get_to(c.log_every);
    m.at("validate_every").get_to(c.validate_every);
    m.at("validation_pairs").get_to(c.validation_pairs);
    m.at("checkpoint_every").get_to(c.checkpoint_every);
    m.at("seed").get_to(c.seed);
    m.at("device").get_to(c.device);
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(fmt::format("recipe: {}", e.what()));
  }
  const auto resolve = [&](std::string& p) {
    p = ExpandRecipeVariables(p);
    if (!p.empty() && !base_dir.empty() && fs::path(p).is_relative())
      p = (fs::path(base_dir) / p).lexically_normal().string();
  };
  resolve(c.photos);
  resolve(c.init);
  resolve(c.init_coarse);
  resolve(c.depth_root);
  resolve(c.depth_pairs);
  c.Check();
  return c;
}

TrainConfig LoadTrainConfig(const std::string& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ReadFile(path, "recipe"));
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(fmt::format("recipe '{}' is not valid JSON: {}", path, e.what()));
  }
  return TrainConfigFromJson(j, fs::path(path).parent_path().string());
}

double LearningRate(const TrainConfig& c, int step) {
  if (step < c.warmup_steps) return c.lr * (step + 1) / (c.warmup_steps + 1);
  const double span = std::max(1, c.steps - c.warmup_steps);
  const double t = std::min(1.0, (step - c.warmup_steps) / span);
  return c.lr * (c.min_lr_ratio + (1 - c.min_lr_ratio) * 0.5 * (1 + std::cos(M_PI * t)));
}

namespace {

// Where a run starts: the checkpoint's network and step when resuming, else the recipe's
// network (from `init`, `init_coarse` or the seed) at step 0.
struct RunStart {
  model::EtoNetwork net{nullptr};
  int step = 0;
  double best_score = -1;
  std::string checkpoint;  // empty for a new run
  nlohmann::json state = nlohmann::json::object();
};

RunStart StartRun(const TrainConfig& c, const std::string& out_dir, bool resume, int rank) {
  RunStart r;
  r.checkpoint = resume ? FindCheckpoint(out_dir) : "";
  ETO_REQUIRE(!resume || !r.checkpoint.empty(),
              "--resume: no checkpoint in '{}' (start without --resume)", out_dir);
  if (!r.checkpoint.empty()) {
    r.state = nlohmann::json::parse(ReadFile(r.checkpoint + "/state.json", "checkpoint state"));
    r.net = model::LoadWeights(r.checkpoint + "/model.etow");
    r.step = r.state.at("step");
    r.best_score = r.state.value("best_score", -1.0);
    return r;  // a resumed run scores the segmentation as its checkpoint does
  }
  if (!c.init.empty()) {
    // The init file's network, turned into the recipe's variant: modules that the file lacks
    // (e.g. the middle refinement of full-m2 started from a full model) start from the seed.
    model::EtoConfig mc = model::ReadWeightsConfig(c.init);
    if (mc.VariantName() != c.variant) mc.ApplyVariant(c.variant);
    torch::manual_seed(c.seed);
    r.net = model::EtoNetwork(mc);
    const auto fresh = model::InitFromWeights(c.init, r.net);
    if (!fresh.empty() && rank == 0)
      std::fprintf(stderr, "eto train: %zu tensors not in %s start from the seed (%s, ...)\n",
                   fresh.size(), c.init.c_str(), fresh.front().c_str());
  } else {
    torch::manual_seed(c.seed);
    model::EtoConfig mc = model::EtoConfig::Preset(c.preset);
    mc.ApplyVariant(c.variant);
    r.net = model::EtoNetwork(mc);
  }
  // A new run scores the segmentation as its recipe says.
  r.net->SetSegVerify(c.seg_verify);
  if (!c.init_coarse.empty()) {
    const auto lacking = model::InitFromWeights(c.init_coarse, r.net, IsCoarse);
    ETO_REQUIRE(lacking.empty(),
                "init_coarse '{}' lacks {} coarse tensor(s) of the network ({}, ...)",
                c.init_coarse, lacking.size(), lacking.front());
  }
  return r;
}

#ifdef ETO_WITH_OPENCV
using DepthPairsSource = data::DepthPairs;
#else
struct DepthPairsSource {};  // the torch-only build trains on photo packs only
#endif

// One step's batch and its ground truth: from the depth pairs on depth steps, else
// synthetic homography pairs of the photos; a pure function of (recipe, step, rank).
struct TrainingBatch {
  torch::Tensor image0, image1;
  std::unique_ptr<data::GroundTruth> truth;
};

TrainingBatch LoadBatch(const TrainConfig& c, int step, int rank, int world,
                        const data::PhotoCollection& photos, DepthPairsSource* depth_pairs,
                        const torch::Device& device) {
  TrainingBatch batch;
#ifdef ETO_WITH_OPENCV
  if (depth_pairs && IsDepthStep(c, step)) {
    auto b = depth_pairs->Load(DepthBatchIndices(c, step, rank, world, depth_pairs->size()),
                               c.pairs, c.seed, device, c.depth_views);
    batch.image0 = b.image0;
    batch.image1 = b.image1;
    batch.truth = std::make_unique<data::DepthGroundTruth>(b.depth0, b.depth1, b.K0, b.K1, b.T_0to1,
                                                           0.1, !depth_pairs->Sparse());
    return batch;
  }
#else
  (void)depth_pairs;
#endif
  auto b = data::MakePairs(photos, false, StepBatchIndices(c, step, rank, world), c.seed, c.pairs,
                           device);
  batch.image0 = b.image0;
  batch.image1 = b.image1;
  batch.truth = data::PairGroundTruth(b);
  return batch;
}

}  // namespace

TrainSummary Train(const TrainConfig& c, const std::string& out_dir, bool resume,
                   bool show_progress, int stop_after, const DistributedOptions& distributed) {
  c.Check();
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  ETO_REQUIRE(fs::is_directory(out_dir), "cannot create output folder '{}'", out_dir);
  const Stage stage = ParseStage(c.stage);
  const torch::Device device(c.device);
  ETO_REQUIRE(!device.is_cuda() || torch::cuda::is_available(),
              "device '{}' requested but CUDA is not available", c.device);

  RunStart run = StartRun(c, out_dir, resume, distributed.rank);
  model::EtoNetwork net = run.net;
  const int start = run.step;
  double best_score = run.best_score;
  const std::string& ckpt = run.checkpoint;
  const nlohmann::json& state = run.state;
  // Frozen: the fine stage's coarse part and the recipe's `freeze`.
  const model::TensorFilter frozen =
      [stage, recipe = model::ModuleFilter(net, c.freeze, "freeze")](const std::string& name) {
        return (stage == Stage::kFine && IsCoarse(name)) || recipe(name);
      };
  net->to(device);
  WriteFileAtomic(out_dir + "/config.json", ToJson(c).dump(2) + "\n");

  std::vector<torch::Tensor> params;
  for (auto& p : net->named_parameters()) {
    const bool keep = frozen(p.key());
    p.value().set_requires_grad(!keep);
    if (!keep) params.push_back(p.value());
  }
  std::unique_ptr<DataParallel> dp;
  if (distributed.enabled()) {
    dp = std::make_unique<DataParallel>(distributed);
    std::vector<torch::Tensor> all;
    for (auto& t : net->parameters()) all.push_back(t);
    for (auto& t : net->buffers()) all.push_back(t);
    dp->Broadcast(all);
  }
  const int rank = dp ? dp->rank() : 0, world = dp ? dp->world_size() : 1;
  torch::optim::AdamW opt(params, torch::optim::AdamWOptions(c.lr).weight_decay(c.weight_decay));
  if (!ckpt.empty()) {
    if (fs::exists(ckpt + "/optimizer.pt")) {
      LoadOptimizer(opt, ckpt + "/optimizer.pt");
    } else {
      // A checkpoint committed without its optimizer state (to keep the repository small):
      // same weights, step and schedule; the AdamW moments start again.
      std::fprintf(stderr, "eto train: %s has no optimizer.pt; resuming with fresh AdamW moments\n",
                   ckpt.c_str());
    }
  }

  const data::PhotoCollection photos(c.photos, net->config().in_channels, c.cache_side,
                                     c.validation_every);
#ifdef ETO_WITH_OPENCV
  std::unique_ptr<DepthPairsSource> depth_pairs;
  if (!c.depth_pairs.empty())
    depth_pairs = data::OpenDepthPairs(c.depth_layout, c.depth_root, c.depth_pairs);
#else
  // The torch-only build reads neither images nor depth maps: only photo packs.
  ETO_REQUIRE(c.depth_pairs.empty(), "depth_pairs needs the OpenCV build of eto");
  const std::unique_ptr<DepthPairsSource> depth_pairs;
  std::fprintf(stderr,
               "eto train: this torch-only build has no validation (it needs OpenCV's "
               "RANSAC); checkpoints only\n");
#endif
  const std::string log_path = out_dir + "/log.jsonl";
  if (!ckpt.empty())
    TruncateLog(log_path, start);
  else
    WriteFileAtomic(log_path, "");
  std::ofstream log(log_path, std::ios::app);

  const std::array<int64_t, 2> size{c.pairs.height, c.pairs.width};
  const int end = stop_after > 0 ? std::min(c.steps, start + stop_after) : c.steps;
  TrainSummary summary;
  ProgressBar bar(show_progress ? end - start : 0, fmt::format("train {}", c.stage));
  const auto t0 = std::chrono::steady_clock::now();
  SetTrainMode(net, frozen);
  net->SetCoarseOnly(stage == Stage::kCoarse);
  for (int step = start; step < end; ++step) {
    const double lr = LearningRate(c, step);
    for (auto& group : opt.param_groups())
      static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
    const TrainingBatch batch = LoadBatch(c, step, rank, world, photos, depth_pairs.get(), device);
    const auto out = net->forward(model::NormaliseImages(batch.image0),
                                  model::NormaliseImages(batch.image1), size, size);
    LossTerms terms = ComputeLosses(out, *batch.truth, size, net->config(), stage, c.loss);
    opt.zero_grad();
    terms.total.backward();
    if (dp) dp->AverageGradients(params);
    double grad_norm = 0;
    if (c.clip_grad > 0) grad_norm = torch::nn::utils::clip_grad_norm_(params, c.clip_grad);
    opt.step();
    summary.last_loss = dp ? dp->Average(terms.total.item<double>()) : terms.total.item<double>();
    ETO_CHECK(std::isfinite(summary.last_loss), "the loss became {} at step {}", summary.last_loss,
              step + 1);

    const int done = step + 1;
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (done % c.log_every == 0 || done == end) {
      nlohmann::json row = {{"step", done},
                            {"lr", lr},
                            {"loss", summary.last_loss},
                            {"grad_norm", grad_norm},
                            {"parts", terms.parts},
                            {"metrics", terms.metrics},
                            {"steps_per_s", (done - start) / std::max(1e-9, elapsed)}};
      log << row.dump() << "\n" << std::flush;
    }
#ifdef ETO_WITH_OPENCV
    if (done % c.validate_every == 0 || done == c.steps) {
      summary.last_validation = Validate(net, photos, c);
      SetTrainMode(net, frozen);
      log << nlohmann::json{{"step", done}, {"validation", summary.last_validation}}.dump() << "\n"
          << std::flush;
      const double score = Score(summary.last_validation);
      if (score > best_score) {
        best_score = score;
        model::SaveWeights(out_dir + "/best.etow", net,
                           {{"trained", true},
                            {"step", done},
                            {"validation", summary.last_validation},
                            {"recipe", ToJson(c)}});
      }
    }
#endif
    if (done % c.checkpoint_every == 0 || done == end) {
      SaveCheckpoint(out_dir, net, opt,
                     {{"step", done},
                      {"best_score", best_score},
                      {"stage", c.stage},
                      {"seconds", elapsed + state.value("seconds", 0.0)}});
    }
    if (show_progress)
      bar.Update(done - start, fmt::format("loss {:.3f} lr {:.1e}", summary.last_loss, lr));
    summary.steps_done = done;
  }
  bar.Finish();
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

void ExportCheckpoint(const std::string& checkpoint, const std::string& out) {
  std::string dir = checkpoint;
  if (!fs::exists(fs::path(dir) / "model.etow")) {
    const std::string found = FindCheckpoint(checkpoint);
    ETO_REQUIRE(!found.empty(),
                "'{}' is neither a checkpoint folder nor a training folder with one", checkpoint);
    dir = found;
  }
  nlohmann::json meta;
  model::EtoNetwork net = model::LoadWeights(dir + "/model.etow", &meta);
  nlohmann::json state;
  if (fs::exists(fs::path(dir) / "state.json"))
    state = nlohmann::json::parse(ReadFile(dir + "/state.json", "checkpoint state"));
  meta["exported_from"] = dir;
  meta["state"] = state;
  model::SaveWeights(out, net, meta);
}

}  // namespace eto::train
