// Writing matches for other programs.
#pragma once

#include <opencv2/core.hpp>

#include <string>

#include "eto/matching/matches.h"

namespace eto {

// Describes where matches came from; written into JSON outputs.
struct MatchInfo {
  std::string image0, image1, method;
  cv::Size size0, size1;
  double match_ms = 0.0;
};

// Writes matches atomically; the format follows the extension:
//  .json: {"image0", "image1", "method", "size0": [w, h], "size1": [w, h], "match_ms",
//          "num_matches", "matches": [[x0, y0, x1, y1, confidence], ...]}
//  .txt (or anything else): one "x0 y0 x1 y1 confidence" line per match.
// Coordinates are original pixels with pixel centres at integers.
void WriteMatches(const std::string& path, const Matches& matches, const MatchInfo& info);
// Throws InvalidInput unless `path` ends in .json or .txt (call it before matching).
void CheckMatchesPath(const std::string& path);

// The JSON object of a .json matches file, as one line of text (no newline).
std::string MatchesToJson(const Matches& matches, const MatchInfo& info);

}  // namespace eto
