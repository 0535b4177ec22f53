// Every matcher setting by one name, and the presets users choose between.
//
// A setting's key is the same everywhere: `eto match --set KEY=VALUE` (and eval, match-pairs),
// `--help-all`, a `--config FILE` JSON object, the Python keywords. Keys of a stage are
// prefixed by it: align.radius, view_search.scales, rewarp.min_distortion. Setting a key
// changes that field of MatcherOptions and nothing else.
#pragma once

#include <string>
#include <vector>

#include "eto/matching/matcher.h"

namespace eto {

struct MatcherSetting {
  std::string key;
  std::string help;
  // The value of `key` in `options`, as `--set` would write it.
  std::string (*get)(const MatcherOptions& options);
  // Sets `key` in `options` from text; throws InvalidInput for a value it does not accept.
  void (*set)(MatcherOptions& options, const std::string& value);
};

// All settings, in the order `--help-all` lists them.
const std::vector<MatcherSetting>& MatcherSettings();

// Applies "KEY=VALUE"; throws InvalidInput naming the key (and the known keys when it is
// unknown) or the value.
void ApplyMatcherSetting(MatcherOptions& options, const std::string& assignment);
// The same for a JSON object {"KEY": value, ...} (numbers, booleans, strings, arrays of
// numbers for the lists), e.g. the contents of `--config FILE`.
void ApplyMatcherSettingsJson(MatcherOptions& options, const std::string& json_text,
                              const std::string& where);

struct MatcherPreset {
  std::string name;
  std::string summary;  // what it runs, one line
};
// fast, default, accurate, pose (docs/PIPELINE.md; README.md has their figures).
const std::vector<MatcherPreset>& MatcherPresets();

// `--help-all`: every key with its value in `options` and its help.
std::string DescribeMatcherSettings(const MatcherOptions& options);

}  // namespace eto
