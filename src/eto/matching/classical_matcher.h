// Classical detector + descriptor matchers from OpenCV: SIFT, ORB, AKAZE.
#pragma once

#include <memory>

#include "eto/matching/matcher.h"

namespace eto {

// Creates the classical matcher named options.method ("sift", "orb" or "akaze").
// Keypoints are detected on the grayscale image, described, matched by brute force with
// Lowe's ratio test (options.ratio, or options.orb_ratio for ORB) and, when
// options.cross_check, kept only if mutual nearest neighbours. Confidence = 1 - d1/d2.
std::unique_ptr<Matcher> CreateClassicalMatcher(const MatcherOptions& options);

}  // namespace eto
