// eto eval homography --pairs FILE [--method NAME[,NAME...]] [--resize 640] [--ransac-px T] [--json
// OUT] eto eval pose       --pairs FILE [--method NAME[,NAME...]] [--resize 640x480] [--ransac-px
// T] [--json OUT] Both take --plot FILE.png: the cumulative error curves of the methods in one
// picture.
#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>

#include "eto/cli/commands.h"
#include "eto/data/colmap_model.h"
#include "eto/eval/homography_eval.h"
#include "eto/eval/metrics.h"
#include "eto/eval/pose_eval.h"
#include "eto/io/image_io.h"
#include "eto/io/plot.h"
#include "eto/matching/factory.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"
#include "eto/util/parse.h"

namespace eto::cli {

namespace {

struct EvalArgs {
  std::string pairs, images, json, plot, resize, estimator = "ransac";
  std::vector<std::string> scenes;  // eval pose only
  double model_pixel_centre = 0.5;
  double ransac_px = 0.0;
  int warmup = 1;
  bool quiet = false;
  MatcherFlags matcher;
};

// The curve of --plot: % of pairs whose error is at most x, for x in [0, max_x].
Series CumulativeCurve(const std::string& name, const std::vector<double>& errors, double max_x) {
  Series s{name, {}, {}};
  for (int i = 0; i <= 200; ++i) {
    const double x = max_x * i / 200.0;
    s.x.push_back(x);
    s.y.push_back(100.0 * FractionBelow(errors, std::nextafter(x, 1e300)));
  }
  return s;
}

// The axes and title of --plot.
PlotOptions ErrorPlot(const EvalArgs& args, size_t pairs, const std::string& x_label) {
  PlotOptions plot;
  const std::string set = args.pairs.empty()
                              ? fmt::format("{} scenes", args.scenes.size())
                              : std::filesystem::path(args.pairs).filename().string();
  plot.title = fmt::format("{}: {} pairs, resize {}, {} {} px", set, pairs, args.resize,
                           args.estimator, args.ransac_px);
  plot.x_label = x_label;
  plot.y_label = "% of pairs below";
  return plot;
}

// Runs `evaluate(matcher, curves)` for each method of --method; writes --json (the report
// object for one method, an array of them for several) and --plot (the curves each
// evaluation added, in one panel).
template <typename Evaluate>
void RunForEachMethod(const EvalArgs& args, const PlotOptions& plot, Evaluate evaluate) {
  if (!args.plot.empty()) {
    const std::string ext = std::filesystem::path(args.plot).extension().string();
    ETO_REQUIRE(ext == ".png" || ext == ".jpg", "--plot needs a .png or .jpg file, got '{}'",
                args.plot);
  }
  MatcherOptions base = MatcherFromFlags(args.matcher);
  base.resize = ResizeOptions{};  // the protocol resizes; the matcher must not do it again
  std::vector<MatcherOptions> methods;
  for (const auto& name : ParseNames(base.method, "--method")) {
    MatcherOptions o = base;
    o.method = name;
    CreateMatcher(o);  // fail on an unknown name before any evaluation runs
    methods.push_back(o);
  }
  nlohmann::json all = nlohmann::json::array();
  std::vector<Series> curves;
  for (const auto& o : methods) {
    auto matcher = CreateMatcher(o);
    all.push_back(evaluate(*matcher, curves));
  }
  if (!args.json.empty())
    WriteFileAtomic(args.json, (all.size() == 1 ? all[0] : all).dump(2) + "\n");
  if (!args.plot.empty()) {
    SaveImage(args.plot, LinePlot(curves, plot));
    fmt::print("error curves drawn in {}\n", args.plot);
  }
}

void AddCommonFlags(CLI::App* cmd, EvalArgs& args, const std::string& resize_help) {
  cmd->add_option("--pairs", args.pairs, "pairs file");
  cmd->add_option("--images", args.images,
                  "folder the image paths are relative to (default: the "
                  "folder of the pairs file)");
  AddMatcherFlags(cmd, args.matcher, "method, or a comma-separated list to compare");
  cmd->add_option("--resize", args.resize, resize_help)->capture_default_str();
  cmd->add_option("--ransac-px", args.ransac_px, "robust inlier threshold in pixels (> 0)")
      ->capture_default_str();
  cmd->add_option("--estimator", args.estimator, "robust estimator: ransac or magsac")
      ->capture_default_str();
  cmd->add_option("--warmup", args.warmup, "untimed matches of the first pair")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--json", args.json, "write the report as JSON (numbers in percent)");
  cmd->add_option("--plot", args.plot,
                  "draw the cumulative error curves of the methods into FILE.png");
  cmd->add_flag("--quiet,-q", args.quiet, "no progress bar");
}

void RunHomography(const EvalArgs& args) {
  ETO_REQUIRE(!args.pairs.empty(), "--pairs FILE is required");
  HomographyEvalOptions options;
  options.resize = ResizeOptions::Parse(args.resize);
  options.homography.threshold_px = args.ransac_px;
  options.homography.estimator = ParseRobustEstimator(args.estimator);
  options.warmup = args.warmup;
  options.Check();
  const auto pairs = ReadHomographyPairs(args.pairs, args.images);
  const PlotOptions plot = ErrorPlot(args, pairs.size(), "mean corner error (px)");
  RunForEachMethod(args, plot, [&](Matcher& matcher, std::vector<Series>& curves) {
    const HomographyEvalReport report = EvaluateHomography(matcher, pairs, options, !args.quiet);
    fmt::print("{}\n", FormatTable(report));
    std::vector<double> errors;
    for (const auto& r : report.per_pair) errors.push_back(r.corner_error);
    curves.push_back(CumulativeCurve(report.method, errors, 10.0));
    return ToJson(report);
  });
}

// A scene folder's pose pairs: SCENE/pairs_with_gt.txt (names relative to SCENE), or a
// COLMAP model SCENE/sparse (text or binary) with a plain pair list SCENE/pairs.txt (names as
// in the model, relative to SCENE/images if that folder exists, else to SCENE).
std::vector<PosePair> ScenePairs(const std::string& scene, double pixel_centre) {
  namespace fs = std::filesystem;
  const fs::path dir(scene);
  std::error_code ec;
  ETO_REQUIRE(fs::is_directory(dir, ec), "scene folder '{}' does not exist", scene);
  std::vector<PosePair> pairs;
  if (fs::exists(dir / "pairs_with_gt.txt", ec)) {
    pairs = ReadPosePairs((dir / "pairs_with_gt.txt").string(), scene);
  } else {
    ETO_REQUIRE(fs::exists(dir / "sparse", ec) && fs::exists(dir / "pairs.txt", ec),
                "scene folder '{}' has neither pairs_with_gt.txt nor a COLMAP model sparse/ with "
                "a pair list pairs.txt",
                scene);
    const ColmapModel model = ReadColmapModel((dir / "sparse").string(), pixel_centre);
    const auto names = ReadNamePairs((dir / "pairs.txt").string());
    const fs::path images = fs::is_directory(dir / "images", ec) ? dir / "images" : dir;
    pairs = PosePairsFromModel(model, names, images.string());
  }
  return pairs;
}

// eval pose --scenes: each method on each scene, then the pooled figures of all their pairs.
void RunPoseScenes(const EvalArgs& args, const PoseEvalOptions& options) {
  std::vector<std::pair<std::string, std::vector<PosePair>>> scenes;
  size_t total = 0;
  for (const auto& dir : args.scenes) {
    const std::string name = std::filesystem::path(dir).lexically_normal().filename().string();
    scenes.emplace_back(name.empty() ? dir : name, ScenePairs(dir, args.model_pixel_centre));
    total += scenes.back().second.size();
  }
  const PlotOptions plot =
      ErrorPlot(args, total, "pose error: max(rotation, translation) (degrees)");
  RunForEachMethod(args, plot, [&](Matcher& matcher, std::vector<Series>& curves) {
    std::vector<PoseEvalReport> reports;
    nlohmann::json per_scene = nlohmann::json::object();
    for (const auto& [name, pairs] : scenes) {
      PoseEvalReport r = EvaluatePose(matcher, pairs, options, !args.quiet);
      for (auto& row : r.per_pair) row.scene = name;
      fmt::print("scene {}: {}", name, FormatTable(r));
      per_scene[name] = ToJson(r);
      reports.push_back(std::move(r));
    }
    const PoseEvalReport pooled = PoolPoseReports(reports);
    fmt::print("pooled over {} scenes: {}\n", scenes.size(), FormatTable(pooled));
    std::vector<double> errors;
    for (const auto& r : pooled.per_pair) errors.push_back(r.pose_error);
    curves.push_back(CumulativeCurve(pooled.method, errors, 20.0));
    nlohmann::json j = ToJson(pooled);
    j["scenes"] = per_scene;
    return j;
  });
}

void RunPose(const EvalArgs& args) {
  PoseEvalOptions options;
  options.resize = ResizeOptions::Parse(args.resize);
  options.pose.threshold_px = args.ransac_px;
  options.pose.estimator = ParseRobustEstimator(args.estimator);
  options.warmup = args.warmup;
  options.Check();
  ETO_REQUIRE(args.pairs.empty() != args.scenes.empty(),
              "give exactly one of --pairs FILE and --scenes DIR[,DIR...]");
  if (!args.scenes.empty()) return RunPoseScenes(args, options);
  const auto pairs = ReadPosePairs(args.pairs, args.images);
  const PlotOptions plot =
      ErrorPlot(args, pairs.size(), "pose error: max(rotation, translation) (degrees)");
  RunForEachMethod(args, plot, [&](Matcher& matcher, std::vector<Series>& curves) {
    const PoseEvalReport report = EvaluatePose(matcher, pairs, options, !args.quiet);
    fmt::print("{}\n", FormatTable(report));
    std::vector<double> errors;
    for (const auto& r : report.per_pair) errors.push_back(r.pose_error);
    curves.push_back(CumulativeCurve(report.method, errors, 20.0));
    return ToJson(report);
  });
}

}  // namespace

void AddEvalCommand(CLI::App& app) {
  CLI::App* eval = app.add_subcommand("eval", "Evaluate matchers on benchmark pairs");
  eval->require_subcommand(1);

  auto h = std::make_shared<EvalArgs>();
  h->resize = HomographyEvalOptions{}.resize.ToString();
  h->ransac_px = HomographyEvalOptions{}.homography.threshold_px;
  CLI::App* hc = eval->add_subcommand(
      "homography", "Homography protocol: mean corner error accuracy and 1-px point accuracy");
  AddCommonFlags(hc, *h, "resize both images: 640 (longer side), 640x480, none");
  hc->callback([h] { RunHomography(*h); });

  auto p = std::make_shared<EvalArgs>();
  p->resize = PoseEvalOptions{}.resize.ToString();
  p->ransac_px = PoseEvalOptions{}.pose.threshold_px;
  CLI::App* pc = eval->add_subcommand(
      "pose", "Relative pose protocol: AUC of the pose error at 5/10/20 degrees");
  AddCommonFlags(pc, *p, "resize both images (intrinsics follow): 640x480, 640, none");
  pc->add_option("--scenes", p->scenes,
                 "scene folders instead of --pairs (comma-separated): each with "
                 "pairs_with_gt.txt, or a COLMAP model sparse/ and a pair list pairs.txt (images "
                 "in images/, else in the folder); per-scene and pooled figures")
      ->delimiter(',');
  pc->add_option("--model-pixel-centre", p->model_pixel_centre,
                 "--scenes: where the COLMAP models put the top-left pixel's centre (COLMAP: "
                 "0.5; eto and OpenCV: 0)")
      ->capture_default_str();
  pc->callback([p] { RunPose(*p); });
}

}  // namespace eto::cli
