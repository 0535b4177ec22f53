// eto bench [--size WxH] [--variants full,base8-basic,...] [--network small] [--model FILE]
//           [--dtype f32|bf16] [--device cpu] [--iters N] [--warmup N] [--json OUT]
// eto bench --pipeline PAIRS [--methods eto,sift] [--presets fast,default,...] ...: the whole
//           pipeline per pair (eto/cli/pipeline_bench.h; the OpenCV build only)
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "eto/cli/commands.h"
#include "eto/eval/metrics.h"
#include "eto/model/grid.h"
#include "eto/model/image_tensor.h"
#include "eto/model/layers.h"
#include "eto/model/weights.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"
#include "eto/util/runtime.h"
#include "eto/util/timer.h"
#ifdef ETO_WITH_OPENCV
#include "eto/cli/pipeline_bench.h"
#endif

namespace eto::cli {

namespace {

struct BenchArgs {
  std::string size = "640x480", variants = "full,base8-basic", preset = "small", model, json;
  std::string dtype = "f32", device = "cpu";
  int iters = 20, warmup = 10;
  std::vector<std::string> sets;
  bool refine_all = true;
};

const char* kStages[] = {"backbone", "transformer",  "hypotheses",
                         "decoder",  "segmentation", "refinement"};

// The benchmark pair, made with torch alone (the same in the OpenCV and the torch-only
// build): a multi-scale random texture and a copy of it seen through a fixed homography,
// normalised network inputs [1, C, h, w] with h, w padded up to multiples of 32.
std::pair<torch::Tensor, torch::Tensor> MakeBenchPair(int w, int h, int channels,
                                                      const torch::Device& device) {
  namespace F = torch::nn::functional;
  auto gen = at::detail::createCPUGenerator(1);
  torch::Tensor texture = torch::zeros({1, channels, h, w});
  for (int cell : {64, 16, 4}) {
    const auto coarse = torch::rand({1, channels, h / cell + 2, w / cell + 2}, gen);
    texture += F::interpolate(coarse, F::InterpolateFuncOptions()
                                          .size(std::vector<int64_t>{h, w})
                                          .mode(torch::kBilinear)
                                          .align_corners(false)) /
               3.0;
  }
  // x1 = H x0 with H = [0.95 -0.05 0.03w; 0.05 0.95 0.02h; 1e-5 0 1]; sample image 0 at H^-1.
  const auto H = torch::tensor({{0.95, -0.05, 0.03 * w}, {0.05, 0.95, 0.02 * h}, {1e-5, 0.0, 1.0}},
                               torch::kDouble);
  const auto Hi = torch::linalg::inv(H).to(torch::kFloat);
  const auto ys = torch::arange(h, torch::kFloat), xs = torch::arange(w, torch::kFloat);
  const auto g = torch::meshgrid({ys, xs}, "ij");
  const auto pts = torch::stack({g[1], g[0], torch::ones_like(g[0])}, -1).view({-1, 3});
  const auto src = torch::matmul(pts, Hi.t());
  const auto u = (src.select(1, 0) / src.select(1, 2) + 0.5) / w * 2 - 1;
  const auto v = (src.select(1, 1) / src.select(1, 2) + 0.5) / h * 2 - 1;
  const auto grid = torch::stack({u, v}, -1).view({1, h, w, 2});
  const auto warped =
      F::grid_sample(texture, grid, F::GridSampleFuncOptions().align_corners(false));
  const auto pad = [&](const torch::Tensor& t) {
    const int64_t ph = (h + model::kSizeMultiple - 1) / model::kSizeMultiple * model::kSizeMultiple;
    const int64_t pw = (w + model::kSizeMultiple - 1) / model::kSizeMultiple * model::kSizeMultiple;
    return F::pad(model::NormaliseImages(t), F::PadFuncOptions({0, pw - w, 0, ph - h})).to(device);
  };
  return {pad(texture), pad(warped)};
}

nlohmann::json BenchOne(const std::string& name, model::EtoNetwork network, const BenchArgs& a,
                        const torch::Tensor& image0, const torch::Tensor& image1,
                        std::array<int64_t, 2> valid) {
  const torch::Device device(a.device);
  // Without --set: thresholds 0, every candidate kept (the worst case, the same work for any
  // weights).
  model::InferenceSettings settings = InferenceFromAssignments(a.sets);
  if (!settings.coarse_threshold) settings.coarse_threshold = 0.f;
  if (!settings.fine_threshold) settings.fine_threshold = 0.f;
  network->Apply(settings);
  network->SetRefineAll(a.refine_all);
  network->eval();
  model::FuseForInference(*network);
  network->to(device);
  network->SetBf16(a.dtype == "bf16");
  torch::InferenceMode guard;
  // One pair, as the matcher runs it: inputs on the device, the kept matches back on the CPU.
  const auto run = [&](model::StageTimes* times) {
    const auto out = network->forward(image0, image1, valid, valid, times);
    return out.keep.sum().item<int64_t>();  // synchronises with the device
  };
  double gflops = 0;
  int64_t matches = 0;
  {
    model::FlopCount flops;
    matches = run(nullptr);
    gflops = flops.total() / 1e9;
  }
  for (int i = 0; i < a.warmup; ++i) run(nullptr);
  std::vector<double> total;
  std::map<std::string, std::vector<double>> stages;
  for (int i = 0; i < a.iters; ++i) {
    model::StageTimes times;
    Timer timer;
    run(&times);
    total.push_back(timer.ElapsedMs());
    for (const auto& [stage, ms] : times) stages[stage].push_back(ms);
  }
  nlohmann::json j;
  j["name"] = name;
  j["median_ms"] = Median(total);
  nlohmann::json st = nlohmann::json::object();
  for (const char* s : kStages)
    if (stages.count(s)) st[s] = Median(stages[s]);
  j["stages"] = st;
  j["params"] = model::CountParameters(*network);
  j["gflops"] = gflops;
  j["matches"] = matches;
  return j;
}

void RunBench(const BenchArgs& a) {
  struct {
    int width = 0, height = 0;
  } size;
  char x = 0, rest = 0;
  ETO_REQUIRE(std::sscanf(a.size.c_str(), "%d%c%d%c", &size.width, &x, &size.height, &rest) == 3 &&
                  x == 'x' && size.width >= 32 && size.height >= 32 && size.width <= 8192 &&
                  size.height <= 8192,
              "--size must be WxH with sides in [32, 8192], e.g. 640x480; got '{}'", a.size);
  ETO_REQUIRE(a.dtype == "f32" || a.dtype == "bf16", "--dtype must be f32 or bf16");
  ETO_REQUIRE(a.iters >= 1 && a.warmup >= 0, "--iters must be >= 1 and --warmup >= 0");
  ETO_REQUIRE(a.device == "cpu" || torch::cuda::is_available(),
              "--device {}: this build or machine has no CUDA", a.device);

  std::vector<std::pair<std::string, model::EtoNetwork>> nets;
  if (!a.model.empty()) {
    model::EtoNetwork net = model::LoadWeights(a.model);
    nets.emplace_back(net->config().VariantName(), net);
  } else {
    std::stringstream ss(a.variants);
    std::string v;
    while (std::getline(ss, v, ',')) {
      if (v.empty()) continue;
      model::EtoConfig c = model::EtoConfig::Preset(a.preset);
      c.ApplyVariant(v);
      torch::manual_seed(0);
      nets.emplace_back(v, model::EtoNetwork(c));
    }
  }
  ETO_REQUIRE(!nets.empty(), "no variant to benchmark");
  nlohmann::json report = {{"size", a.size},
                           {"threads", NumThreads()},
                           {"dtype", a.dtype},
                           {"device", a.device},
                           {"preset", a.model.empty() ? a.preset : "model:" + a.model},
                           {"iters", a.iters},
                           {"warmup", a.warmup},
                           {"refine_all", a.refine_all}};
  nlohmann::json rows = nlohmann::json::array();
  fmt::print("eto bench | {} | {} threads | {} | {} | median of {} after {} warm-up\n", a.size,
             NumThreads(), a.dtype, a.device, a.iters, a.warmup);
  fmt::print("{:<12} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8} {:>7} {:>7}\n", "variant",
             "ms", "backbone", "transf", "hypoth", "decoder", "segment", "refine", "params",
             "GFLOPs", "matches");
  for (auto& [name, net] : nets) {
    const auto [image0, image1] =
        MakeBenchPair(size.width, size.height, net->config().in_channels, torch::Device(a.device));
    const nlohmann::json r = BenchOne(name, net, a, image0, image1, {size.height, size.width});
    std::string line = fmt::format("{:<12} {:>9.1f}", name, r["median_ms"].get<double>());
    for (const char* s : kStages)
      line += r["stages"].contains(s) ? fmt::format(" {:>9.1f}", r["stages"][s].get<double>())
                                      : fmt::format(" {:>9}", "-");
    line += fmt::format(" {:>7.2f}M {:>7.1f} {:>7}", r["params"].get<int64_t>() / 1e6,
                        r["gflops"].get<double>(), r["matches"].get<int64_t>());
    fmt::print("{}\n", line);
    std::fflush(stdout);
    rows.push_back(r);
  }
  report["variants"] = rows;
  if (!a.json.empty()) WriteFileAtomic(a.json, report.dump(2) + "\n");
}

}  // namespace

void AddBenchCommand(CLI::App& app) {
  auto a = std::make_shared<BenchArgs>();
  CLI::App* cmd = app.add_subcommand(
      "bench", "Time the ETO network variants on a generated pair (median ms, stages, GFLOPs)");
  cmd->add_option("--size", a->size, "image size WxH")->capture_default_str();
  cmd->add_option(
         "--variants", a->variants,
         "comma-separated: full, uni-noseg, basic, base32-h, base32-noh, base8, base8-basic")
      ->capture_default_str();
  cmd->add_option("--network", a->preset, "network sizes for the variants: paper, small, tiny")
      ->capture_default_str();
  cmd->add_option("--model", a->model, "time this weights file instead of the variants");
  cmd->add_option("--dtype", a->dtype, "f32 or bf16")->capture_default_str();
  cmd->add_option("--device", a->device, "cpu or cuda")->capture_default_str();
  cmd->add_option("--iters", a->iters, "timed runs")->capture_default_str();
  cmd->add_option("--warmup", a->warmup, "untimed runs first")->capture_default_str();
  AddInferenceSetFlag(cmd, a->sets);  // thresholds default to 0 here: every candidate refined
  cmd->add_flag("!--no-refine-all", a->refine_all,
                "refine only the candidates that pass the coarse checks (default: refine every "
                "candidate, the same work for every variant)");
  cmd->add_option("--json", a->json, "write the figures as JSON");
#ifdef ETO_WITH_OPENCV
  auto p = std::make_shared<PipelineBenchArgs>();
  p->matcher.resize = "max:640";
  cmd->add_option("--pipeline", p->pairs,
                  "time the whole pipeline (decode, matcher stages, estimator) per pair over "
                  "this pair list (image paths first on each line) instead of the network");
  cmd->add_option("--images", p->images,
                  "--pipeline: folder the pair list's names are relative to (default: the "
                  "list's folder)");
  cmd->add_option("--methods", p->methods, "--pipeline: methods to time")->capture_default_str();
  cmd->add_option("--presets", p->presets, "--pipeline: eto presets to time")
      ->capture_default_str();
  cmd->add_option("--resize", p->matcher.resize, "--pipeline: resize before matching")
      ->capture_default_str();
  cmd->add_option("--limit", p->limit, "--pipeline: time the first N pairs only (0: all)")
      ->capture_default_str();
  cmd->callback([a, p, cmd] {
    if (p->pairs.empty()) return RunBench(*a);
    p->matcher.model = a->model;
    p->matcher.dtype = a->dtype;
    p->matcher.device = a->device;
    p->matcher.sets = a->sets;
    p->json = a->json;
    p->warmup = cmd->count("--warmup") ? a->warmup : 1;
    RunPipelineBench(*p);
  });
#else
  cmd->callback([a] { RunBench(*a); });
#endif
}

}  // namespace eto::cli
