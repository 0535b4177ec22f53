// eto eval homography --pairs FILE [--method NAME[,NAME...]] [--resize 640] [--ransac-px T] [--json OUT]
// eto eval pose       --pairs FILE [--method NAME[,NAME...]] [--resize 640x480] [--ransac-px T] [--json OUT]
#include <fmt/format.h>

#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "eto/cli/commands.h"
#include "eto/eval/homography_eval.h"
#include "eto/eval/pose_eval.h"
#include "eto/matchers/factory.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto::cli {

namespace {

struct EvalArgs {
  std::string pairs, images, json, resize, estimator = "ransac";
  double ransac_px = 0.0;
  int warmup = 1;
  bool quiet = false;
  MatcherFlags matcher;
};

std::vector<std::string> SplitMethods(const std::string& list) {
  std::vector<std::string> out;
  std::stringstream ss(list);
  std::string m;
  while (std::getline(ss, m, ','))
    if (!m.empty()) out.push_back(m);
  ETO_REQUIRE(!out.empty(), "--method: no method named");
  return out;
}

// Runs `evaluate(matcher)` for each method of --method and writes --json: the report
// object for one method, an array of them for several.
template <typename Evaluate>
void RunForEachMethod(const EvalArgs& args, Evaluate evaluate) {
  MatcherOptions base = MatcherFromFlags(args.matcher);
  base.resize = ResizeOptions{};  // the protocol resizes; the matcher must not do it again
  std::vector<MatcherOptions> methods;
  for (const auto& name : SplitMethods(base.method)) {
    MatcherOptions o = base;
    o.method = name;
    CreateMatcher(o);  // fail on an unknown name before any evaluation runs
    methods.push_back(o);
  }
  nlohmann::json all = nlohmann::json::array();
  for (const auto& o : methods) {
    auto matcher = CreateMatcher(o);
    all.push_back(evaluate(*matcher));
  }
  if (!args.json.empty())
    WriteFileAtomic(args.json, (all.size() == 1 ? all[0] : all).dump(2) + "\n");
}

void AddCommonFlags(CLI::App* cmd, EvalArgs& args, const std::string& resize_help) {
  cmd->add_option("--pairs", args.pairs, "pairs file")->required();
  cmd->add_option("--images", args.images, "folder the image paths are relative to (default: the "
                                           "folder of the pairs file)");
  AddMatcherFlags(cmd, args.matcher, "method, or a comma-separated list to compare");
  cmd->add_option("--resize", args.resize, resize_help)->capture_default_str();
  cmd->add_option("--ransac-px", args.ransac_px, "robust inlier threshold in pixels")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--estimator", args.estimator, "robust estimator: ransac or magsac")
      ->capture_default_str();
  cmd->add_option("--warmup", args.warmup, "untimed matches of the first pair")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--json", args.json, "write the report as JSON (numbers in percent)");
  cmd->add_flag("--quiet,-q", args.quiet, "no progress bar");
}

void RunHomography(const EvalArgs& args) {
  HomographyEvalOptions options;
  options.resize = ResizeOptions::Parse(args.resize);
  options.homography.threshold_px = args.ransac_px;
  options.homography.estimator = ParseRobustEstimator(args.estimator);
  options.warmup = args.warmup;
  options.Check();
  const auto pairs = ReadHomographyPairs(args.pairs, args.images);
  RunForEachMethod(args, [&](Matcher& matcher) {
    const HomographyEvalReport report = EvaluateHomography(matcher, pairs, options, !args.quiet);
    fmt::print("{}\n", FormatTable(report));
    return ToJson(report);
  });
}

void RunPose(const EvalArgs& args) {
  PoseEvalOptions options;
  options.resize = ResizeOptions::Parse(args.resize);
  options.pose.threshold_px = args.ransac_px;
  options.pose.estimator = ParseRobustEstimator(args.estimator);
  options.warmup = args.warmup;
  options.Check();
  const auto pairs = ReadPosePairs(args.pairs, args.images);
  RunForEachMethod(args, [&](Matcher& matcher) {
    const PoseEvalReport report = EvaluatePose(matcher, pairs, options, !args.quiet);
    fmt::print("{}\n", FormatTable(report));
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
  pc->callback([p] { RunPose(*p); });
}

}  // namespace eto::cli
