// eto bench [--size WxH] [--variants full,base8-basic,...] [--preset small] [--model FILE]
//           [--dtype f32|bf16] [--device cpu] [--iters N] [--warmup N] [--json OUT]
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "eto/cli/commands.h"
#include "eto/eval/metrics.h"
#include "eto/image/synthetic.h"
#include "eto/model/eto_matcher.h"
#include "eto/model/layers.h"
#include "eto/model/weights.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"
#include "eto/util/runtime.h"
#include "eto/util/timer.h"

namespace eto::cli {

namespace {

struct BenchArgs {
  std::string size = "640x480", variants = "full,base8-basic", preset = "small", model, json;
  std::string dtype = "f32", device = "cpu";
  int iters = 20, warmup = 10;
  float coarse_threshold = 0.f, fine_threshold = 0.f;
  bool refine_all = true;
};

const char* kStages[] = {"backbone", "transformer", "hypotheses", "decoder", "segmentation",
                         "refinement"};

nlohmann::json BenchOne(const std::string& name, model::EtoNetwork network, const BenchArgs& a,
                        const cv::Mat& image0, const cv::Mat& image1) {
  const torch::Device device(a.device);
  network->SetThresholds(a.coarse_threshold, a.fine_threshold);
  network->SetRefineAll(a.refine_all);
  network->eval();
  model::FuseBatchNorms(*network);
  network->to(device);
  const bool bf16 = a.dtype == "bf16";
  double gflops = 0;
  size_t matches = 0;
  {
    model::FlopCount flops;
    matches = model::MatchWithNetwork(network, image0, image1, device, bf16).size();
    gflops = flops.total() / 1e9;
  }
  for (int i = 0; i < a.warmup; ++i) model::MatchWithNetwork(network, image0, image1, device, bf16);
  std::vector<double> total;
  std::map<std::string, std::vector<double>> stages;
  for (int i = 0; i < a.iters; ++i) {
    model::StageTimes times;
    Timer timer;
    model::MatchWithNetwork(network, image0, image1, device, bf16, &times);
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
  const ResizeOptions size = ResizeOptions::Parse(a.size);
  ETO_REQUIRE(size.mode == ResizeOptions::Mode::kFixed, "--size must be WxH, e.g. 640x480");
  ETO_REQUIRE(a.dtype == "f32" || a.dtype == "bf16", "--dtype must be f32 or bf16");
  ETO_REQUIRE(a.iters >= 1 && a.warmup >= 0, "--iters must be >= 1 and --warmup >= 0");
  ETO_REQUIRE(a.device == "cpu" || torch::cuda::is_available(),
              "--device {}: this build or machine has no CUDA", a.device);
  // A textured image and a warped copy of it.
  const cv::Size s(size.width, size.height);
  const cv::Mat image0 = MakeTexturedImage(s, 1);
  const cv::Matx33d H(0.95, -0.05, 0.03 * s.width, 0.05, 0.95, 0.02 * s.height, 1e-5, 0, 1);
  const cv::Mat image1 = WarpImage(image0, H, s);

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
    const nlohmann::json r = BenchOne(name, net, a, image0, image1);
    std::string line = fmt::format("{:<12} {:>9.1f}", name, r["median_ms"].get<double>());
    for (const char* s : kStages)
      line += r["stages"].contains(s) ? fmt::format(" {:>9.1f}", r["stages"][s].get<double>())
                                      : fmt::format(" {:>9}", "-");
    line += fmt::format(" {:>7.2f}M {:>7.1f} {:>7}", r["params"].get<int64_t>() / 1e6,
                        r["gflops"].get<double>(), r["matches"].get<size_t>());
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
  cmd->add_option("--variants", a->variants,
                  "comma-separated: full, uni-noseg, basic, base32-h, base32-noh, base8, base8-basic")
      ->capture_default_str();
  cmd->add_option("--preset", a->preset, "network sizes for the variants: paper, small, tiny")
      ->capture_default_str();
  cmd->add_option("--model", a->model, "time this weights file instead of the variants");
  cmd->add_option("--dtype", a->dtype, "f32 or bf16")->capture_default_str();
  cmd->add_option("--device", a->device, "cpu or cuda")->capture_default_str();
  cmd->add_option("--iters", a->iters, "timed runs")->capture_default_str();
  cmd->add_option("--warmup", a->warmup, "untimed runs first")->capture_default_str();
  cmd->add_option("--coarse-threshold", a->coarse_threshold,
                  "coarse threshold while timing (0: refine every candidate, the worst case)")
      ->capture_default_str();
  cmd->add_option("--fine-threshold", a->fine_threshold, "fine threshold while timing")
      ->capture_default_str();
  cmd->add_flag("!--no-refine-all", a->refine_all,
                "refine only the candidates that pass the coarse checks (default: refine every "
                "candidate, the same work for every variant)");
  cmd->add_option("--json", a->json, "write the figures as JSON");
  cmd->callback([a] { RunBench(*a); });
}

}  // namespace eto::cli
