// Creating matchers by name: the one place that knows every method eto ships.
//
//   eto::MatcherOptions options;   // options.method = "sift", "orb", "akaze", ...
//   auto matcher = eto::CreateMatcher(options);
//   eto::Matches m = matcher->Match(image0, image1);
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "eto/core/matcher.h"

namespace eto {

// Names of all methods, in a stable order.
std::vector<std::string> MatcherNames();

// One-line description of a method ("" when unknown).
std::string MatcherDescription(const std::string& name);

// Creates the matcher named options.method after checking the options; throws InvalidInput
// listing the known names when the method is unknown.
std::unique_ptr<Matcher> CreateMatcher(const MatcherOptions& options);

}  // namespace eto
