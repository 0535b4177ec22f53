// The relative-pose protocol (LoFTR / SuperGlue; docs/EVALUATION.md).
//
// For each pair: resize both images (default: 640x480), scale the intrinsics with the same
// transform, match, fit the essential matrix (pixel threshold / mean focal) and recover the
// pose; pose error = max(rotation error, translation angle error folded for the sign).
// A failed fit counts as an infinite error. Summary: AUC of the cumulative error curve at
// 5 / 10 / 20 degrees (in %) and the median match time.
// Epipolar precision (does not depend on RANSAC): the share of a pair's matches whose
// symmetric epipolar distance under the TRUE pose (EpipolarErrors, pixels of the resized
// images) is below 1 / 5 px, averaged over the pairs (a pair without matches counts 0). On
// a handful of pairs the AUC swings with a few lucky RANSAC fits; the precision says how
// many of the matches are right.
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <map>
#include <string>
#include <vector>

#include "eto/matching/matcher.h"
#include "eto/data/pairs.h"
#include "eto/geometry/pose.h"
#include "eto/image/image.h"

namespace eto {

struct PoseEvalOptions {
  ResizeOptions resize = ResizeOptions::Parse("640x480");
  PoseOptions pose;
  std::vector<double> auc_thresholds = {5.0, 10.0, 20.0};
  std::vector<double> precision_px = {1.0, 5.0};
  int warmup = 1;

  void Check() const;
};

struct PosePairResult {
  std::string scene;  // the scene the pair belongs to (eval pose --scenes); may be empty
  std::string name0, name1;
  int num_matches = 0;
  int num_inliers = 0;
  double rotation_error = 0.0;         // degrees; +inf when no pose was found
  double translation_error = 0.0;      // degrees; +inf when no pose was found
  double pose_error = 0.0;             // max of the two
  std::map<double, double> precision;  // threshold (px) -> share of the matches in %
  double match_ms = 0.0;
};

struct PoseEvalReport {
  std::string method;
  PoseEvalOptions options;
  std::vector<PosePairResult> per_pair;
  std::map<double, double> auc;        // threshold (deg) -> AUC in %
  std::map<double, double> precision;  // threshold (px) -> mean over the pairs, in %
  double median_ms = 0.0;
  double mean_matches = 0.0;
};

PoseEvalReport EvaluatePose(Matcher& matcher, const std::vector<PosePair>& pairs,
                            const PoseEvalOptions& options, bool show_progress = true);

// Recomputes a report's summary (AUC, precision, median time, mean matches) from its
// per-pair rows and options.
void Summarize(PoseEvalReport& report);
// One report over the pairs of several (of one method and options): the pooled figures.
PoseEvalReport PoolPoseReports(const std::vector<PoseEvalReport>& reports);

// The JSON of `eto eval pose --json` (AUC in percent).
nlohmann::json ToJson(const PoseEvalReport& report);
std::string FormatTable(const PoseEvalReport& report);

}  // namespace eto
