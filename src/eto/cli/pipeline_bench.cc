// eto bench --pipeline PAIRS: the whole matching pipeline timed per pair over a pair list,
// per method and preset, with the time of each stage (eto/util/profile.h).
#include "eto/cli/pipeline_bench.h"

#include <fmt/format.h>

#include <algorithm>
#include <nlohmann/json.hpp>

#include "eto/data/pairs.h"
#include "eto/eval/metrics.h"
#include "eto/io/image_io.h"
#include "eto/matching/factory.h"
#include "eto/matching/view_search.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"
#include "eto/util/parse.h"
#include "eto/util/profile.h"
#include "eto/util/runtime.h"
#include "eto/util/timer.h"

namespace eto::cli {

namespace {

// Stages in pipeline order (others a method records follow, by name).
const char* kStageOrder[] = {"decode",       "resize",      "detect",     "descriptor matching",
                             "backbone",     "transformer", "hypotheses", "decoder",
                             "segmentation", "refinement",  "readout",    "patch alignment",
                             "view search",  "rewarp",      "estimator"};

struct Row {
  std::string method, preset;
  std::vector<double> total_ms;
  std::vector<double> match_ms;  // the Match() call alone: no decoding, no estimator
  Profile profile;               // summed over the timed pairs
};

Row Run(const MatcherOptions& options, const std::string& preset,
        const std::vector<std::pair<std::string, std::string>>& pairs, int warmup) {
  auto matcher = CreateMatcher(options);
  Row row{options.method, preset, {}, {}, {}};
  // Returns the time of the Match() call.
  const auto one = [&](const std::pair<std::string, std::string>& pair, Profile& profile) {
    ProfileScope scope(profile);
    StageTimer decode("decode");
    const cv::Mat image0 = LoadImage(pair.first), image1 = LoadImage(pair.second);
    decode.Stop();
    Timer match;
    const Matches m = matcher->Match(image0, image1);
    const double match_ms = match.ElapsedMs();
    StageTimer estimator("estimator");
    FundamentalInliers(m.keypoints0, m.keypoints1, 1.0);
    return match_ms;
  };
  for (int i = 0; i < warmup; ++i) {
    Profile ignored;
    one(pairs[i % pairs.size()], ignored);
  }
  for (const auto& pair : pairs) {
    Profile profile;
    Timer timer;
    row.match_ms.push_back(one(pair, profile));
    row.total_ms.push_back(timer.ElapsedMs());
    row.profile.Add(profile);
  }
  return row;
}

std::vector<std::string> StageNames(const std::vector<Row>& rows) {
  std::vector<std::string> names;
  for (const char* s : kStageOrder)
    for (const Row& r : rows)
      if (r.profile.ms.count(s)) {
        names.push_back(s);
        break;
      }
  for (const Row& r : rows)
    for (const auto& [stage, ms] : r.profile.ms)
      if (std::find(names.begin(), names.end(), stage) == names.end()) names.push_back(stage);
  return names;
}

}  // namespace

void RunPipelineBench(const PipelineBenchArgs& a) {
  ETO_REQUIRE(a.warmup >= 0, "--warmup must be >= 0, got {}", a.warmup);
  ETO_REQUIRE(a.limit >= 0, "--limit must be >= 0, got {}", a.limit);
  auto pairs = ReadImagePairs(a.pairs, a.images);
  if (a.limit > 0 && static_cast<size_t>(a.limit) < pairs.size()) pairs.resize(a.limit);

  // Every configuration is built (and so checked) before any is timed.
  std::vector<std::pair<MatcherOptions, std::string>> configs;
  for (const auto& method : ParseNames(a.methods, "--methods")) {
    const bool presets = method == "eto";
    for (const auto& preset :
         presets ? ParseNames(a.presets, "--presets") : std::vector<std::string>{"default"}) {
      MatcherFlags flags = a.matcher;
      flags.method = method;
      flags.preset = preset;
      MatcherOptions o = MatcherFromFlags(flags);
      CreateMatcher(o);
      configs.emplace_back(o, presets ? preset : "-");
    }
  }
  fmt::print("eto bench --pipeline | {} pairs of {} | resize {} | {} threads | {} | {}\n",
             pairs.size(), a.pairs, a.matcher.resize.empty() ? "preset's" : a.matcher.resize,
             NumThreads(), a.matcher.dtype, a.matcher.device);
  std::vector<Row> rows;
  for (const auto& [options, preset] : configs) {
    rows.push_back(Run(options, preset, pairs, a.warmup));
    const Row& r = rows.back();
    fmt::print("  {} {}: median {:.1f} ms, p90 {:.1f} ms (the Match() call: {:.1f}, {:.1f})\n",
               r.method, r.preset, Median(r.total_ms), Quantile(r.total_ms, 0.9),
               Median(r.match_ms), Quantile(r.match_ms, 0.9));
    std::fflush(stdout);
  }

  const std::vector<std::string> stages = StageNames(rows);
  const double n = static_cast<double>(pairs.size());
  fmt::print(
      "\nms per pair: median and 90th percentile of the whole pair and of the Match() call "
      "(the whole pair less decoding and the estimator); stages: mean\n");
  std::string header = fmt::format("{:<8} {:<9} {:>8} {:>8} {:>8} {:>8}", "method", "preset",
                                   "median", "p90", "match", "match90");
  for (const auto& s : stages) header += fmt::format(" {:>11.11}", s);
  header += fmt::format(" {:>7}", "passes");
  fmt::print("{}\n", header);
  nlohmann::json report = {{"pairs_file", a.pairs},      {"pairs", pairs.size()},
                           {"resize", a.matcher.resize}, {"threads", NumThreads()},
                           {"dtype", a.matcher.dtype},   {"device", a.matcher.device},
                           {"warmup", a.warmup}};
  nlohmann::json json_rows = nlohmann::json::array();
  for (const Row& r : rows) {
    std::string line = fmt::format("{:<8} {:<9} {:>8.1f} {:>8.1f} {:>8.1f} {:>8.1f}", r.method,
                                   r.preset, Median(r.total_ms), Quantile(r.total_ms, 0.9),
                                   Median(r.match_ms), Quantile(r.match_ms, 0.9));
    nlohmann::json st = nlohmann::json::object();
    for (const auto& s : stages) {
      const auto it = r.profile.ms.find(s);
      if (it == r.profile.ms.end()) {
        line += fmt::format(" {:>11}", "-");
        continue;
      }
      line += fmt::format(" {:>11.1f}", it->second / n);
      st[s] = it->second / n;
    }
    const auto passes = r.profile.counts.find("network passes");
    const double per_pair = passes == r.profile.counts.end() ? 1.0 : passes->second / n;
    line += fmt::format(" {:>7.2f}", per_pair);
    fmt::print("{}\n", line);
    json_rows.push_back({{"method", r.method},
                         {"preset", r.preset},
                         {"median_ms", Median(r.total_ms)},
                         {"p90_ms", Quantile(r.total_ms, 0.9)},
                         {"match_median_ms", Median(r.match_ms)},
                         {"match_p90_ms", Quantile(r.match_ms, 0.9)},
                         {"mean_stage_ms", st},
                         {"passes_per_pair", per_pair},
                         {"pair_ms", r.total_ms},
                         {"match_ms", r.match_ms}});
  }
  report["rows"] = json_rows;
  if (!a.json.empty()) WriteFileAtomic(a.json, report.dump(2) + "\n");
}

}  // namespace eto::cli
