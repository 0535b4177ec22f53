#include "eto/matching/settings.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>

#include "eto/util/check.h"
#include "eto/util/parse.h"

namespace eto {

namespace {

std::string StageUseName(StageUse use) {
  switch (use) {
    case StageUse::kAuto:
      return "auto";
    case StageUse::kOn:
      return "on";
    case StageUse::kOff:
      return "off";
  }
  return "auto";
}

template <typename T>
std::string Optional(const std::optional<T>& v) {
  return v ? fmt::format("{}", *v) : std::string("model");
}

// "model" unsets an inference setting (the model's own value again).
void SetInference(MatcherOptions& o, const std::string& key, const std::string& value) {
  if (value == "model") {
    model::InferenceSettings& s = o.inference;
    if (key == "coarse_threshold") s.coarse_threshold.reset();
    if (key == "fine_threshold") s.fine_threshold.reset();
    if (key == "peak_radius") s.peak_radius.reset();
    if (key == "seg_verify") s.seg_verify.reset();
    return;
  }
  SetInferenceSetting(o.inference, key, value);
}

std::string Help(const char* key) {
  for (const auto& [k, help] : model::InferenceSettingKeys())
    if (k == key) return help + "; 'model' restores it";
  return {};
}

#define ETO_NUMBER(KEY, FIELD, TYPE, HELP)                                                   \
  MatcherSetting {                                                                           \
    KEY, HELP, [](const MatcherOptions& o) { return fmt::format("{}", o.FIELD); },           \
        [](MatcherOptions& o, const std::string& v) { o.FIELD = ParseNumber<TYPE>(v, KEY); } \
  }
#define ETO_BOOL(KEY, FIELD, HELP)                                                              \
  MatcherSetting {                                                                              \
    KEY, HELP, [](const MatcherOptions& o) { return std::string(o.FIELD ? "true" : "false"); }, \
        [](MatcherOptions& o, const std::string& v) { o.FIELD = ParseBool(v, KEY); }            \
  }
#define ETO_LIST(KEY, FIELD, TYPE, HELP)                                                           \
  MatcherSetting {                                                                                 \
    KEY, HELP, [](const MatcherOptions& o) { return fmt::format("{}", fmt::join(o.FIELD, ",")); }, \
        [](MatcherOptions& o, const std::string& v) { o.FIELD = ParseList<TYPE>(v, KEY); }         \
  }
#define ETO_STAGE(KEY, FIELD, HELP)                                                      \
  MatcherSetting {                                                                       \
    KEY, HELP, [](const MatcherOptions& o) { return StageUseName(o.FIELD); },            \
        [](MatcherOptions& o, const std::string& v) { o.FIELD = ParseStageUse(v, KEY); } \
  }
#define ETO_INFERENCE(KEY, FIELD)                                                        \
  MatcherSetting {                                                                       \
    KEY, Help(KEY), [](const MatcherOptions& o) { return Optional(o.inference.FIELD); }, \
        [](MatcherOptions& o, const std::string& v) { SetInference(o, KEY, v); }         \
  }
#define ETO_TEXT(KEY, FIELD, HELP)                                   \
  MatcherSetting {                                                   \
    KEY, HELP, [](const MatcherOptions& o) { return o.FIELD; },      \
        [](MatcherOptions& o, const std::string& v) { o.FIELD = v; } \
  }

}  // namespace

const std::vector<MatcherSetting>& MatcherSettings() {
  static const std::vector<MatcherSetting> settings = {
      ETO_TEXT("method", method, "matching method: eto, sift, orb, akaze (`eto methods`)"),
      ETO_TEXT("model", model_path, "eto: weights file (empty: the shipped model)"),
      ETO_TEXT("device", device, "eto: cpu, cuda or cuda:N"),
      ETO_TEXT("dtype", dtype, "eto: f32 or bf16"),
      MatcherSetting{
          "resize",
          "resize before matching: none, 640 (longer side), max:1600 (only shrink), "
          "640x480; matches are always in original pixels",
          [](const MatcherOptions& o) { return o.resize.ToString(); },
          [](MatcherOptions& o, const std::string& v) { o.resize = ResizeOptions::Parse(v); }},
      ETO_INFERENCE("coarse_threshold", coarse_threshold),
      ETO_INFERENCE("fine_threshold", fine_threshold),
      ETO_INFERENCE("peak_radius", peak_radius),
      ETO_INFERENCE("seg_verify", seg_verify),
      ETO_BOOL("align", align_patches,
               "eto: patch alignment after the network (false: the network's own targets)"),
      ETO_NUMBER("align.radius", alignment.radius, int, "patch radius (pixels)"),
      ETO_NUMBER("align.step", alignment.sample_step, int,
                 "patches sampled every this many pixels (divides the radius)"),
      ETO_NUMBER("align.iterations", alignment.iterations, int,
                 "Gauss-Newton steps per match, at most"),
      ETO_NUMBER("align.converged_px", alignment.converged_px, double,
                 "a step moving the target less than this ends the iterations (pixels)"),
      ETO_NUMBER("align.max_shift", alignment.max_shift_px, double,
                 "a target moved further keeps the network's position (pixels)"),
      ETO_NUMBER("align.blur", alignment.blur_sigma, double,
                 "Gaussian smoothing of both images first (sigma, pixels; 0: none)"),
      ETO_NUMBER("align.min_texture", alignment.min_texture, double,
                 "patches with less texture (smallest normalised gradient eigenvalue) keep the "
                 "network's target"),
      ETO_NUMBER(
          "align.min_contrast", alignment.min_contrast, double,
          "patches with a smaller intensity deviation (0-1 scale) keep the network's target"),
      ETO_NUMBER("align.min_zncc", alignment.min_zncc, double,
                 "drop matches whose aligned patches correlate less (ZNCC; -1: keep all)"),
      ETO_BOOL("align.keep_unaligned", alignment.keep_unaligned,
               "keep the matches alignment leaves where they were, at the network's target "
               "(false: drop them)"),
      ETO_BOOL("align.affine", alignment.affine,
               "sample image 1's patch through the match's hypothesis (false: unwarped)"),
      ETO_BOOL(
          "align.estimate_affine", alignment.estimate_affine,
          "estimate each patch's linear map with its shift (6 parameters; false: the shift alone)"),
      ETO_NUMBER("align.affine_damping", alignment.affine_damping, double,
                 "Levenberg damping of the linear map's entries"),
      ETO_NUMBER(
          "align.max_affine_change", alignment.max_affine_change, double,
          "a match whose linear map changes more (largest entry) keeps the network's target"),
      ETO_STAGE("view_search", view_search.use,
                "match image 0 also shrunk / turned / tilted when the first view's matches are "
                "not explained by a fundamental matrix: auto (eto does, the classical methods "
                "do not), on, off"),
      ETO_LIST("view_search.scales", view_search.scales, double,
               "scale ratios to try, e.g. 1,0.5,2 (< 1 shrinks image 0, > 1 image 1)"),
      ETO_LIST("view_search.rotations", view_search.rotations, int,
               "rotations of image 0 to try, degrees counter-clockwise: 0, 90, 180, -90"),
      ETO_LIST(
          "view_search.tilts", view_search.tilts, double,
          "simulated tilts to try, e.g. 1,4,0.25 (> 1 narrows image 0 to 1/t, < 1 image 1 to t)"),
      ETO_LIST("view_search.tilt_directions", view_search.tilt_directions, double,
               "directions the tilts narrow along, degrees in [0, 180), e.g. 0,45,90,135"),
      ETO_NUMBER("view_search.min_inliers", view_search.min_inliers, int,
                 "a view is accepted with at least this many fundamental-matrix inliers"),
      ETO_NUMBER("view_search.accept_inlier_ratio", view_search.accept_inlier_ratio, double,
                 "... making up at least this share of its matches"),
      ETO_NUMBER("view_search.ransac_px", view_search.ransac_px, double,
                 "the fundamental matrix's RANSAC threshold (pixels)"),
      ETO_STAGE("rewarp", rewarp.use,
                "match again with image 0 warped into near alignment by the first pass's "
                "homography: auto (eto does, the classical methods do not), on, off"),
      ETO_NUMBER("rewarp.min_distortion", rewarp.min_distortion, double,
                 "only pairs whose homography bends image 0 this far from a translation "
                 "(fraction of its diagonal; 0: every pair)"),
      ETO_NUMBER("rewarp.ransac_px", rewarp.ransac_px, double,
                 "RANSAC threshold of the first pass's homography (pixels)"),
      ETO_NUMBER("rewarp.min_inliers", rewarp.min_inliers, int,
                 "the homography needs at least this many inliers"),
      ETO_NUMBER("rewarp.compare_px", rewarp.compare_px, double,
                 "the passes are compared by fundamental-matrix inliers at this threshold on "
                 "near-planar pairs (pixels)"),
      ETO_NUMBER("rewarp.planar_share", rewarp.planar_share, double,
                 "a pair is near-planar when its homography explains this share of the first "
                 "pass's matches"),
      ETO_NUMBER("time_budget_ms", time_budget_ms, double,
                 "milliseconds a pair may take (0: no limit): further views and the rewarp run "
                 "only while their predicted cost fits; the first pass always runs"),
      ETO_NUMBER("max_features", max_features, int, "classical methods: features per image"),
      ETO_NUMBER("ratio", ratio, float, "SIFT / AKAZE: ratio test threshold"),
      ETO_NUMBER("orb_ratio", orb_ratio, float, "ORB: ratio test threshold"),
      ETO_BOOL("cross_check", cross_check,
               "classical methods: keep mutual nearest neighbours only"),
  };
  return settings;
}

void ApplyMatcherSetting(MatcherOptions& options, const std::string& assignment) {
  const auto [key, value] = model::SplitAssignment(assignment);
  for (const MatcherSetting& s : MatcherSettings()) {
    if (s.key == key) {
      s.set(options, value);
      return;
    }
  }
  std::vector<std::string> keys;
  for (const MatcherSetting& s : MatcherSettings()) keys.push_back(s.key);
  throw InvalidInput(fmt::format("unknown setting '{}' (`--help-all` lists them): {}", key,
                                 fmt::join(keys, ", ")));
}

void ApplyMatcherSettingsJson(MatcherOptions& options, const std::string& json_text,
                              const std::string& where) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(json_text);
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(fmt::format("{} is not valid JSON: {}", where, e.what()));
  }
  ETO_REQUIRE(j.is_object(),
              "{}: expected a JSON object of settings, e.g. {{\"fine_threshold\": 0.1}}", where);
  for (const auto& [key, value] : j.items()) {
    std::string text;
    if (value.is_string())
      text = value.get<std::string>();
    else if (value.is_boolean())
      text = value.get<bool>() ? "true" : "false";
    else if (value.is_number())
      text = value.dump();
    else if (value.is_array()) {
      std::vector<std::string> items;
      for (const auto& v : value) {
        ETO_REQUIRE(v.is_number(), "{}: '{}' must be a number or a list of numbers", where, key);
        items.push_back(v.dump());
      }
      text = fmt::format("{}", fmt::join(items, ","));
    } else {
      throw InvalidInput(fmt::format("{}: '{}' has a value of an unsupported type", where, key));
    }
    try {
      ApplyMatcherSetting(options, key + "=" + text);
    } catch (const InvalidInput& e) {
      throw InvalidInput(fmt::format("{}: {}", where, e.what()));
    }
  }
}

const std::vector<MatcherPreset>& MatcherPresets() {
  static const std::vector<MatcherPreset> presets = {
      {"fast",
       "one network pass with patch alignment, dropping the matches it cannot align: no view "
       "search, no rewarp"},
      {"default",
       "one pass, then view search and rewarp where the first pass does not explain the pair"},
      {"accurate",
       "default, with tilted views (ASIFT tilts 4 and 1/4 along 4 directions) in the search"},
      {"pose",
       "default with a lower fine threshold (0.1): more matches for relative pose (SfM, SLAM)"},
  };
  return presets;
}

MatcherOptions MatcherOptions::FromPreset(const std::string& name) {
  MatcherOptions o;
  if (name == "default" || name.empty()) return o;
  if (name == "fast") {
    o.view_search.use = StageUse::kOff;
    o.rewarp.use = StageUse::kOff;
    // Posed validation AUC@10 +5.4 (paired bootstrap 5th percentile +1.9), and a tenth faster
    // (docs/EXPERIMENTS.md).
    o.alignment.keep_unaligned = false;
  } else if (name == "accurate") {
    o.view_search.tilts = {1, 4, 0.25};
    o.view_search.tilt_directions = {0, 45, 90, 135};
  } else if (name == "pose") {
    o.inference.fine_threshold = 0.1f;
  } else {
    std::vector<std::string> names;
    for (const auto& p : MatcherPresets()) names.push_back(p.name);
    throw InvalidInput(
        fmt::format("unknown preset '{}'; presets: {}", name, fmt::join(names, ", ")));
  }
  return o;
}

std::string DescribeMatcherSettings(const MatcherOptions& options) {
  std::string out =
      "Settings (--set KEY=VALUE, repeatable; or --config FILE with a JSON object):\n";
  for (const MatcherSetting& s : MatcherSettings())
    out += fmt::format("  {:<30} {:<14} {}\n", s.key, s.get(options), s.help);
  out += "\nPresets (--preset NAME; --set applies on top):\n";
  for (const MatcherPreset& p : MatcherPresets())
    out += fmt::format("  {:<10} {}\n", p.name, p.summary);
  return out;
}

}  // namespace eto
