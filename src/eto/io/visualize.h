// Pictures of matches.
#pragma once

#include <opencv2/core.hpp>

#include "eto/matching/matches.h"

namespace eto {

struct MatchDrawOptions {
  // The taller image is scaled to this height (0: keep sizes; images are never enlarged).
  int max_height = 720;
  // At most this many match lines, evenly subsampled (0: all).
  int max_lines = 600;
  int thickness = 1;
};

// Both images side by side (image 0 left), each match a line coloured by confidence with
// the turbo colour map (blue: low, red: high). Returns 8-bit BGR.
cv::Mat DrawMatches(const cv::Mat& image0, const cv::Mat& image1, const Matches& matches,
                    const MatchDrawOptions& options = {});

}  // namespace eto
