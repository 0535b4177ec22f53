// The homography protocol (HPatches style; docs/EVALUATION.md).
//
// For each pair: resize both images (default: longer side to 640), express the ground-truth
// H in the resized pixels, match, fit H with a robust estimator, and measure
//  * the mean corner error of the fitted H (a failed fit counts as an infinite error);
//  * the fraction of matches whose transfer error under the ground truth is < 1 px.
// Summary: % of pairs with corner error below each threshold, the mean over pairs of the
// 1-px point accuracy (in %, a pair without matches counts 0), and the median match time.
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <map>
#include <string>
#include <vector>

#include "eto/matching/matcher.h"
#include "eto/data/pairs.h"
#include "eto/geometry/homography.h"
#include "eto/image/image.h"

namespace eto {

struct HomographyEvalOptions {
  ResizeOptions resize = ResizeOptions::Parse("640");
  HomographyOptions homography;
  std::vector<double> corner_thresholds = {1.0, 3.0, 5.0};
  double point_threshold_px = 1.0;
  // Untimed matches of the first pair before timing (lets lazy initialisation happen).
  int warmup = 1;

  void Check() const;
};

struct HomographyPairResult {
  std::string name0, name1, group;
  int num_matches = 0;
  int num_inliers = 0;
  double corner_error = 0.0;    // px in resized image 1; +inf when no H was found
  double point_accuracy = 0.0;  // fraction of matches within point_threshold_px
  double match_ms = 0.0;
};

struct HomographySummary {
  int pairs = 0;
  std::map<double, double> corner_accuracy;  // threshold -> % of pairs below it
  double point_accuracy = 0.0;               // %
  double median_ms = 0.0;
  double mean_matches = 0.0;
};

struct HomographyEvalReport {
  std::string method;
  HomographyEvalOptions options;
  std::vector<HomographyPairResult> per_pair;
  HomographySummary overall;
  std::map<std::string, HomographySummary> groups;
};

HomographyEvalReport EvaluateHomography(Matcher& matcher, const std::vector<HomographyPair>& pairs,
                                        const HomographyEvalOptions& options,
                                        bool show_progress = true);

HomographySummary SummarizeHomography(const std::vector<HomographyPairResult>& rows,
                                      const HomographyEvalOptions& options);

// The JSON of `eto eval homography --json` (numbers in percent).
nlohmann::json ToJson(const HomographyEvalReport& report);
// A readable table: one row per group and one overall.
std::string FormatTable(const HomographyEvalReport& report);

}  // namespace eto
