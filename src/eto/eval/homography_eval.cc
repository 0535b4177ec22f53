#include "eto/eval/homography_eval.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "eto/eval/metrics.h"
#include "eto/io/image_io.h"
#include "eto/util/check.h"
#include "eto/util/progress.h"
#include "eto/util/timer.h"

namespace eto {

void HomographyEvalOptions::Check() const {
  resize.Check();
  homography.Check();
  ETO_REQUIRE(!corner_thresholds.empty(), "at least one corner threshold is needed");
  for (double t : corner_thresholds)
    ETO_REQUIRE(t > 0.0, "corner thresholds must be positive, got {}", t);
  ETO_REQUIRE(point_threshold_px > 0.0, "point threshold must be positive");
  ETO_REQUIRE(warmup >= 0, "warmup must be >= 0");
}

HomographyEvalReport EvaluateHomography(Matcher& matcher, const std::vector<HomographyPair>& pairs,
                                        const HomographyEvalOptions& options, bool show_progress) {
  options.Check();
  HomographyEvalReport report;
  report.method = matcher.Name();
  report.options = options;
  ProgressBar bar(show_progress ? pairs.size() : 0, "eval homography");
  for (size_t i = 0; i < pairs.size(); ++i) {
    const HomographyPair& pair = pairs[i];
    const ResizedImage im0 = ResizeImage(LoadImage(pair.image0), options.resize);
    const ResizedImage im1 = ResizeImage(LoadImage(pair.image1), options.resize);
    if (i == 0)
      for (int w = 0; w < options.warmup; ++w) matcher.Match(im0.image, im1.image);
    // Ground truth in resized pixels: x1' = T1 H T0^-1 x0'.
    const cv::Matx33d H_gt =
        NormalizeHomography(im1.transform.Matrix() * pair.H * im0.transform.Matrix().inv());

    HomographyPairResult row;
    row.name0 = pair.name0;
    row.name1 = pair.name1;
    row.group = pair.group;
    Timer timer;
    const Matches m = matcher.Match(im0.image, im1.image);
    row.match_ms = timer.ElapsedMs();
    row.num_matches = static_cast<int>(m.size());
    row.point_accuracy =
        FractionBelow(TransferErrors(H_gt, m.keypoints0, m.keypoints1), options.point_threshold_px);
    row.corner_error = std::numeric_limits<double>::infinity();
    if (const auto fit = EstimateHomography(m.keypoints0, m.keypoints1, options.homography)) {
      row.num_inliers = fit->num_inliers;
      row.corner_error = MeanCornerError(fit->H, H_gt, im0.valid_size);
    }
    report.per_pair.push_back(row);
    if (show_progress)
      bar.Update(i + 1,
                 fmt::format("{} matches, corner err {:.2f}px", row.num_matches, row.corner_error));
  }
  bar.Finish();
  report.overall = SummarizeHomography(report.per_pair, options);
  std::map<std::string, std::vector<HomographyPairResult>> by_group;
  for (const auto& r : report.per_pair) by_group[r.group].push_back(r);
  for (const auto& [g, rows] : by_group) report.groups[g] = SummarizeHomography(rows, options);
  return report;
}

HomographySummary SummarizeHomography(const std::vector<HomographyPairResult>& rows,
                                      const HomographyEvalOptions& options) {
  HomographySummary s;
  s.pairs = static_cast<int>(rows.size());
  std::vector<double> corner, point, ms;
  double matches = 0;
  for (const auto& r : rows) {
    corner.push_back(r.corner_error);
    point.push_back(r.point_accuracy);
    ms.push_back(r.match_ms);
    matches += r.num_matches;
  }
  for (double t : options.corner_thresholds)
    s.corner_accuracy[t] = 100.0 * FractionBelow(corner, t);
  double sum = 0;
  for (double p : point) sum += p;
  s.point_accuracy = rows.empty() ? 0.0 : 100.0 * sum / rows.size();
  s.median_ms = Median(ms);
  s.mean_matches = rows.empty() ? 0.0 : matches / rows.size();
  return s;
}

namespace {

std::string ThresholdKey(double t) { return fmt::format("{:g}", t); }

nlohmann::json SummaryJson(const HomographySummary& s) {
  nlohmann::json j;
  j["pairs"] = s.pairs;
  nlohmann::json acc = nlohmann::json::object();
  for (const auto& [t, v] : s.corner_accuracy) acc[ThresholdKey(t)] = v;
  j["corner_acc"] = acc;
  j["point_acc_1px"] = s.point_accuracy;
  j["median_ms"] = s.median_ms;
  j["mean_matches"] = s.mean_matches;
  return j;
}

}  // namespace

nlohmann::json ToJson(const HomographyEvalReport& report) {
  nlohmann::json j = SummaryJson(report.overall);
  j["method"] = report.method;
  j["resize"] = report.options.resize.ToString();
  j["estimator"] = ToString(report.options.homography.estimator);
  j["ransac_px"] = report.options.homography.threshold_px;
  nlohmann::json groups = nlohmann::json::object();
  for (const auto& [g, s] : report.groups) groups[g] = SummaryJson(s);
  j["groups"] = groups;
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& r : report.per_pair) {
    rows.push_back({{"image0", r.name0},
                    {"image1", r.name1},
                    {"group", r.group},
                    {"matches", r.num_matches},
                    {"inliers", r.num_inliers},
                    {"corner_error_px", FiniteOrNull(r.corner_error)},
                    {"point_acc_1px", 100.0 * r.point_accuracy},
                    {"match_ms", r.match_ms}});
  }
  j["per_pair"] = rows;
  return j;
}

std::string FormatTable(const HomographyEvalReport& report) {
  std::string header = fmt::format("{:<16} {:>5}", "group", "pairs");
  for (double t : report.options.corner_thresholds)
    header += fmt::format(" {:>8}", fmt::format("<{:g}px", t));
  header += fmt::format(" {:>9} {:>9} {:>9}\n", "pt<1px", "matches", "ms");
  const auto row = [&](const std::string& name, const HomographySummary& s) {
    std::string line = fmt::format("{:<16} {:>5}", name, s.pairs);
    for (const auto& [t, v] : s.corner_accuracy) line += fmt::format(" {:>7.1f}%", v);
    line += fmt::format(" {:>8.1f}% {:>9.0f} {:>9.1f}\n", s.point_accuracy, s.mean_matches,
                        s.median_ms);
    return line;
  };
  std::string out = fmt::format(
      "method {} | resize {} | {} threshold {:g}px | corner accuracy = % pairs with mean "
      "corner error below\n",
      report.method, report.options.resize.ToString(),
      ToString(report.options.homography.estimator), report.options.homography.threshold_px);
  out += header;
  for (const auto& [g, s] : report.groups) out += row(g, s);
  out += row("ALL", report.overall);
  return out;
}

}  // namespace eto
