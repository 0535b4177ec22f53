#include "eto/eval/pose_eval.h"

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

void PoseEvalOptions::Check() const {
  resize.Check();
  pose.Check();
  ETO_REQUIRE(!auc_thresholds.empty(), "at least one AUC threshold is needed");
  for (double t : auc_thresholds)
    ETO_REQUIRE(t > 0.0, "AUC thresholds must be positive, got {}", t);
  for (double t : precision_px)
    ETO_REQUIRE(t > 0.0, "epipolar precision thresholds must be positive, got {}", t);
  ETO_REQUIRE(warmup >= 0, "warmup must be >= 0");
}

PoseEvalReport EvaluatePose(Matcher& matcher, const std::vector<PosePair>& pairs,
                            const PoseEvalOptions& options, bool show_progress) {
  options.Check();
  PoseEvalReport report;
  report.method = matcher.Name();
  report.options = options;
  ProgressBar bar(show_progress ? pairs.size() : 0, "eval pose");
  for (size_t i = 0; i < pairs.size(); ++i) {
    const PosePair& pair = pairs[i];
    const ResizedImage im0 = ResizeImage(LoadImage(pair.image0), options.resize);
    const ResizedImage im1 = ResizeImage(LoadImage(pair.image1), options.resize);
    if (i == 0)
      for (int w = 0; w < options.warmup; ++w) matcher.Match(im0.image, im1.image);
    const cv::Matx33d K0 = im0.transform.Matrix() * pair.K0;
    const cv::Matx33d K1 = im1.transform.Matrix() * pair.K1;

    PosePairResult row;
    row.name0 = pair.name0;
    row.name1 = pair.name1;
    Timer timer;
    const Matches m = matcher.Match(im0.image, im1.image);
    row.match_ms = timer.ElapsedMs();
    row.num_matches = static_cast<int>(m.size());
    const double inf = std::numeric_limits<double>::infinity();
    row.rotation_error = row.translation_error = row.pose_error = inf;
    if (const auto pose = EstimateRelativePose(m.keypoints0, m.keypoints1, K0, K1, options.pose)) {
      row.num_inliers = pose->num_inliers;
      row.rotation_error = RotationErrorDeg(pair.R, pose->R);
      row.translation_error = TranslationErrorDeg(pair.t, pose->t);
      row.pose_error = std::max(row.rotation_error, row.translation_error);
    }
    // A pair without translation has no epipolar geometry: no precision for it.
    if (cv::norm(pair.t) > 1e-12) {
      const auto epi = EpipolarErrors(m.keypoints0, m.keypoints1, K0, K1, pair.R, pair.t);
      for (double t : options.precision_px) row.precision[t] = 100.0 * FractionBelow(epi, t);
    }
    report.per_pair.push_back(row);
    if (show_progress)
      bar.Update(i + 1,
                 fmt::format("{} matches, pose err {:.1f}deg", row.num_matches, row.pose_error));
  }
  bar.Finish();
  Summarize(report);
  return report;
}

void Summarize(PoseEvalReport& report) {
  std::vector<double> errors, ms;
  double matches = 0;
  int epipolar_pairs = 0;
  report.precision.clear();
  for (double t : report.options.precision_px) report.precision[t] = 0.0;
  for (const PosePairResult& row : report.per_pair) {
    errors.push_back(row.pose_error);
    ms.push_back(row.match_ms);
    matches += row.num_matches;
    if (row.precision.empty()) continue;  // no translation: no epipolar geometry
    for (auto& [t, sum] : report.precision) sum += row.precision.at(t);
    ++epipolar_pairs;
  }
  report.auc.clear();
  for (double t : report.options.auc_thresholds) report.auc[t] = 100.0 * CumulativeAuc(errors, t);
  // No pair with a translation: the precision is undefined (NaN: "n/a", null in JSON), not
  // left out.
  for (auto& [t, sum] : report.precision)
    sum = epipolar_pairs > 0 ? sum / epipolar_pairs : std::numeric_limits<double>::quiet_NaN();
  report.median_ms = Median(ms);
  report.mean_matches = report.per_pair.empty() ? 0.0 : matches / report.per_pair.size();
}

PoseEvalReport PoolPoseReports(const std::vector<PoseEvalReport>& reports) {
  ETO_REQUIRE(!reports.empty(), "no report to pool");
  PoseEvalReport pooled;
  pooled.method = reports[0].method;
  pooled.options = reports[0].options;
  for (const PoseEvalReport& r : reports)
    pooled.per_pair.insert(pooled.per_pair.end(), r.per_pair.begin(), r.per_pair.end());
  Summarize(pooled);
  return pooled;
}

nlohmann::json ToJson(const PoseEvalReport& report) {
  nlohmann::json j;
  j["method"] = report.method;
  j["pairs"] = report.per_pair.size();
  j["resize"] = report.options.resize.ToString();
  j["estimator"] = ToString(report.options.pose.estimator);
  j["ransac_px"] = report.options.pose.threshold_px;
  nlohmann::json auc = nlohmann::json::object();
  for (const auto& [t, v] : report.auc) auc[fmt::format("{:g}", t)] = v;
  j["auc"] = auc;
  nlohmann::json precision = nlohmann::json::object();
  for (const auto& [t, v] : report.precision) precision[fmt::format("{:g}", t)] = FiniteOrNull(v);
  j["epipolar_precision"] = precision;
  j["median_ms"] = report.median_ms;
  j["mean_matches"] = report.mean_matches;
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& r : report.per_pair) {
    nlohmann::json pair_precision = nlohmann::json::object();
    for (const auto& [t, v] : r.precision) pair_precision[fmt::format("{:g}", t)] = v;
    rows.push_back({{"image0", r.name0},
                    {"image1", r.name1},
                    {"matches", r.num_matches},
                    {"inliers", r.num_inliers},
                    {"R_error_deg", FiniteOrNull(r.rotation_error)},
                    {"t_error_deg", FiniteOrNull(r.translation_error)},
                    {"pose_error_deg", FiniteOrNull(r.pose_error)},
                    {"epipolar_precision", pair_precision},
                    {"match_ms", r.match_ms}});
    if (!r.scene.empty()) rows.back()["scene"] = r.scene;
  }
  j["per_pair"] = rows;
  return j;
}

std::string FormatTable(const PoseEvalReport& report) {
  std::string out =
      fmt::format("method {} | resize {} | {} threshold {:g}px | {} pairs\n", report.method,
                  report.options.resize.ToString(), ToString(report.options.pose.estimator),
                  report.options.pose.threshold_px, report.per_pair.size());
  std::string head, vals;
  for (const auto& [t, v] : report.auc) {
    head += fmt::format(" {:>8}", fmt::format("AUC@{:g}", t));
    vals += fmt::format(" {:>8.2f}", v);
  }
  for (const auto& [t, v] : report.precision) {
    head += fmt::format(" {:>8}", fmt::format("P@{:g}px", t));
    vals += std::isfinite(v) ? fmt::format(" {:>7.1f}%", v) : fmt::format(" {:>8}", "n/a");
  }
  out += head + fmt::format(" {:>9} {:>9}\n", "matches", "ms");
  out += vals + fmt::format(" {:>9.0f} {:>9.1f}\n", report.mean_matches, report.median_ms);
  return out;
}

}  // namespace eto
