#include "eto/model/inference_settings.h"

#include <fmt/format.h>

#include "eto/util/check.h"
#include "eto/util/parse.h"

namespace eto::model {

void InferenceSettings::Check() const {
  for (const auto& [name, value] : {std::pair{"coarse_threshold", coarse_threshold},
                                    std::pair{"fine_threshold", fine_threshold}})
    if (value)
      ETO_REQUIRE(*value >= 0.f && *value < 1.f,
                  "confidence thresholds must lie in [0, 1): {} got {}", name, *value);
  if (peak_radius)
    ETO_REQUIRE(*peak_radius >= 0 && *peak_radius <= 7,
                "peak_radius must be between 0 and 7 cells, got {}", *peak_radius);
}

std::string InferenceSettings::ToString() const {
  const auto show = [](const auto& v) {
    return v ? fmt::format("{}", *v) : std::string("(model)");
  };
  return fmt::format("coarse_threshold={} fine_threshold={} peak_radius={} seg_verify={}",
                     show(coarse_threshold), show(fine_threshold), show(peak_radius),
                     show(seg_verify));
}

const std::vector<std::pair<std::string, std::string>>& InferenceSettingKeys() {
  static const std::vector<std::pair<std::string, std::string>> keys = {
      {"coarse_threshold",
       "eto: coarse confidence a match needs, in [0, 1) (default: the model's)"},
      {"fine_threshold",
       "eto: refinement confidence a match needs, in [0, 1) (default: the model's)"},
      {"peak_radius",
       "eto: refined target = soft-argmax over the cells within this many cells of the heat "
       "map's peak, 0-7; 0: the whole window (default: the model's)"},
      {"seg_verify",
       "eto: score the segmentation's candidates against image 1 (true) or from image 0 alone "
       "(false) (default: the model's)"},
  };
  return keys;
}

std::string InferenceSettingNames() {
  std::string names;
  for (const auto& [key, help] : InferenceSettingKeys()) names += (names.empty() ? "" : ", ") + key;
  return names;
}

bool IsInferenceSetting(const std::string& key) {
  for (const auto& [k, help] : InferenceSettingKeys())
    if (k == key) return true;
  return false;
}

bool SetInferenceSetting(InferenceSettings& s, const std::string& key, const std::string& value) {
  if (key == "coarse_threshold")
    s.coarse_threshold = ParseNumber<float>(value, key);
  else if (key == "fine_threshold")
    s.fine_threshold = ParseNumber<float>(value, key);
  else if (key == "peak_radius")
    s.peak_radius = ParseNumber<int>(value, key);
  else if (key == "seg_verify")
    s.seg_verify = ParseBool(value, key);
  else
    return false;
  s.Check();
  return true;
}

std::pair<std::string, std::string> SplitAssignment(const std::string& assignment) {
  const size_t eq = assignment.find('=');
  ETO_REQUIRE(eq != std::string::npos && eq > 0,
              "'{}' is not a setting: write KEY=VALUE (e.g. fine_threshold=0.1)", assignment);
  return {assignment.substr(0, eq), assignment.substr(eq + 1)};
}

}  // namespace eto::model
