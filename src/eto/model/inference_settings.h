// The inference settings a weights file stores and a matcher may override: the confidence
// thresholds, the refinements' soft-argmax and the segmentation's scoring. Unset (nullopt)
// means the model's own value. One name per setting, the same in `eto match --set`,
// `eto model set --set`, `eto validate --set`, `eto bench --set` and Python keywords.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace eto::model {

struct InferenceSettings {
  std::optional<float> coarse_threshold;  // coarse confidence a match needs, in [0, 1)
  std::optional<float> fine_threshold;    // refinement confidence a match needs, in [0, 1)
  // Refined target = soft-argmax over the window cells within this many cells of the heat
  // map's peak, in [0, 7]; 0: the whole window (the paper's).
  std::optional<int> peak_radius;
  // Segmentation: score each candidate hypothesis against image 1 (true) or from image 0
  // alone (false, the paper's).
  std::optional<bool> seg_verify;

  bool Empty() const { return !coarse_threshold && !fine_threshold && !peak_radius && !seg_verify; }
  // Throws InvalidInput naming the bad setting.
  void Check() const;
  // "coarse_threshold=0.3 fine_threshold=(model)" style text of every key.
  std::string ToString() const;
};

// The keys above with one line of help each, in a fixed order.
const std::vector<std::pair<std::string, std::string>>& InferenceSettingKeys();
// The keys alone, "coarse_threshold, fine_threshold, ...", for help texts and errors.
std::string InferenceSettingNames();
bool IsInferenceSetting(const std::string& key);

// Sets `key` from `value` when it is one of InferenceSettingKeys() and returns true; returns
// false for another key; throws InvalidInput for a value the key does not accept.
bool SetInferenceSetting(InferenceSettings& settings, const std::string& key,
                         const std::string& value);

// Splits "key=value"; throws InvalidInput naming the text when there is no '='.
std::pair<std::string, std::string> SplitAssignment(const std::string& assignment);

}  // namespace eto::model
