// Creating matchers by name: the one place that knows every method eto ships.
//
//   eto::MatcherOptions options;   // method "eto" (the shipped model) or "sift", "orb", ...
//   auto matcher = eto::CreateMatcher(options);
//   eto::Matches m = matcher->Match(image0, image1);
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "eto/matching/matcher.h"

namespace eto {

// Names of all methods, in a stable order.
std::vector<std::string> MatcherNames();

// One-line description of a method ("" when unknown).
std::string MatcherDescription(const std::string& name);

// Creates the matcher named options.method after checking the options; throws InvalidInput
// listing the known names when the method is unknown. The eto method without a model_path
// loads DefaultModelPath().
std::unique_ptr<Matcher> CreateMatcher(const MatcherOptions& options);

// The weights file the eto method uses when MatcherOptions::model_path is empty: the model
// an installed eto ships (<prefix>/share/eto/model.etow, `cmake --install`) beside the running
// program's <prefix>/bin, else the one installed under the configured prefix, else the source
// tree's shipped model (models/README.md; the build's ETO_MODEL cache entry overrides it).
std::string DefaultModelPath();
// The shipped model's file name: models/NAME in the source tree, share/eto/NAME installed.
std::string ShippedModelName();

}  // namespace eto
