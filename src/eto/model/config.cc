#include "eto/model/config.h"

#include <algorithm>

#include <fmt/ranges.h>

#include <nlohmann/json.hpp>

#include "eto/util/check.h"

namespace eto::model {

namespace {

struct Variant {
  const char* name;
  CoarseKind coarse;
  bool homography;
  bool segmentation;
  RefinementKind refinement;
  int mid_window;
};

// The rows of the paper's ablation (Table 5).
constexpr Variant kVariants[] = {
    {"full", CoarseKind::kBase32, true, true, RefinementKind::kUni, 0},
    {"uni-noseg", CoarseKind::kBase32, true, false, RefinementKind::kUni, 0},
    {"basic", CoarseKind::kBase32, true, false, RefinementKind::kBasic, 0},
    {"base32-h", CoarseKind::kBase32, true, false, RefinementKind::kNone, 0},
    {"base32-noh", CoarseKind::kBase32, false, false, RefinementKind::kNone, 0},
    {"base8", CoarseKind::kBase8, false, false, RefinementKind::kNone, 0},
    {"base8-basic", CoarseKind::kBase8, false, false, RefinementKind::kBasic, 0},
    // Ours: full + the middle refinement on M2.
    {"full-m2", CoarseKind::kBase32, true, true, RefinementKind::kUni, 7},
};

// Keys added after the first weights files were written, with the value that reproduces
// the older networks when a file lacks them.
const std::pair<const char*, nlohmann::json> kLaterKeys[] = {
    {"mid_window", 0}, {"seg_verify", false}, {"peak_radius", 0}};

}  // namespace

void EtoConfig::Check() const {
  ETO_REQUIRE(in_channels == 1 || in_channels == 3, "config: in_channels must be 1 or 3, got {}",
              in_channels);
  ETO_REQUIRE(widths.size() == 5, "config: widths needs 5 values (stem, layer1..4), got {}",
              widths.size());
  ETO_REQUIRE(blocks.size() == 4, "config: blocks needs 4 values (layer1..4), got {}",
              blocks.size());
  for (int w : widths) ETO_REQUIRE(w >= 4 && w <= 4096, "config: width {} out of [4, 4096]", w);
  for (int b : blocks) ETO_REQUIRE(b >= 1 && b <= 16, "config: block count {} out of [1, 16]", b);
  ETO_REQUIRE(d_model >= 8 && d_model <= 2048 && heads >= 1 && heads <= 64 && d_model % heads == 0,
              "config: d_model ({}) must be in [8, 2048] and divisible by heads ({}, at most 64)",
              d_model, heads);
  ETO_REQUIRE(layers >= 0 && layers <= 32, "config: layers must be in [0, 32], got {}", layers);
  ETO_REQUIRE(m2_dim >= 4 && m2_dim <= 1024 && m3_dim >= 4 && m3_dim <= 1024 && fine_heads >= 1 &&
                  m3_dim % fine_heads == 0,
              "config: m2_dim/m3_dim must be in [4, 1024] and m3_dim divisible by fine_heads");
  ETO_REQUIRE(corr_groups >= 1 && d_model % corr_groups == 0,
              "config: d_model ({}) must be divisible by corr_groups ({})", d_model, corr_groups);
  ETO_REQUIRE(corr_window >= 1 && corr_window <= 15 && corr_window % 2 == 1,
              "config: corr_window must be odd, at most 15");
  ETO_REQUIRE(fine_window >= 3 && fine_window <= 15 && fine_window % 2 == 1,
              "config: fine_window must be odd, in [3, 15]");
  ETO_REQUIRE(mid_window == 0 || (mid_window >= 3 && mid_window <= 15 && mid_window % 2 == 1),
              "config: mid_window must be 0 (off) or odd, in [3, 15]");
  ETO_REQUIRE(
      mid_window == 0 || refinement == RefinementKind::kUni,
      "config: the middle refinement (mid_window > 0) needs the uni-directional refinement");
  const int smallest_window =
      std::min(refinement == RefinementKind::kBasic ? basic_window : fine_window,
               mid_window > 0 ? mid_window : fine_window);
  ETO_REQUIRE(peak_radius >= 0 && peak_radius <= smallest_window / 2,
              "config: peak_radius must be 0 (the whole window) or at most half the smallest "
              "refinement window ({} cells), got {}",
              smallest_window / 2, peak_radius);
  ETO_REQUIRE(basic_window >= 3 && basic_window <= 15 && basic_window % 2 == 1,
              "config: basic_window must be odd, in [3, 15]");
  ETO_REQUIRE(head_hidden >= 8 && head_hidden <= 4096 && seg_dim >= 4 && seg_dim <= 1024,
              "config: head_hidden in [8, 4096] and seg_dim in [4, 1024]");
  ETO_REQUIRE(coarse_threshold >= 0 && coarse_threshold < 1 && fine_threshold >= 0 &&
                  fine_threshold < 1 && base8_threshold >= 0 && base8_threshold < 1,
              "config: thresholds must lie in [0, 1)");
  ETO_REQUIRE(dual_softmax_temperature > 0, "config: dual_softmax_temperature must be > 0");
  ETO_REQUIRE(coarse == CoarseKind::kBase32 || refinement != RefinementKind::kUni,
              "config: the uni-directional refinement needs the base32 coarse stage");
  ETO_REQUIRE(coarse == CoarseKind::kBase32 || (!homography && !segmentation),
              "config: base8 has no homography hypotheses or segmentation");
  ETO_REQUIRE(homography || !segmentation, "config: segmentation needs homography hypotheses");
}

EtoConfig EtoConfig::Preset(const std::string& name) {
  EtoConfig c;
  if (name == "paper") return c;
  if (name == "small") {
    c.widths = {32, 32, 64, 128, 192};
    c.d_model = 128;
    c.heads = 2;  // head width 64, as in the paper's config (256 / 4)
    c.layers = 4;
    c.m2_dim = 64;
    c.m3_dim = 32;
    c.corr_groups = 16;
    c.head_hidden = 128;
    c.seg_dim = 64;
    return c;
  }
  if (name == "tiny") {
    c.widths = {8, 8, 16, 16, 32};
    c.blocks = {1, 1, 1, 1};
    c.d_model = 32;
    c.heads = 2;
    c.layers = 1;
    c.m2_dim = 16;
    c.m3_dim = 8;
    c.fine_heads = 2;
    c.corr_groups = 8;
    c.head_hidden = 32;
    c.seg_dim = 16;
    return c;
  }
  throw InvalidInput(fmt::format("unknown model preset '{}'; available: {}", name,
                                 fmt::join(PresetNames(), ", ")));
}

std::vector<std::string> EtoConfig::PresetNames() { return {"paper", "small", "tiny"}; }

void EtoConfig::ApplyVariant(const std::string& name) {
  for (const Variant& v : kVariants) {
    if (name == v.name) {
      coarse = v.coarse;
      homography = v.homography;
      segmentation = v.segmentation;
      refinement = v.refinement;
      mid_window = v.mid_window;
      return;
    }
  }
  throw InvalidInput(
      fmt::format("unknown variant '{}'; available: {}", name, fmt::join(VariantNames(), ", ")));
}

std::vector<std::string> EtoConfig::VariantNames() {
  std::vector<std::string> names;
  for (const Variant& v : kVariants) names.emplace_back(v.name);
  return names;
}

std::string EtoConfig::VariantName() const {
  for (const Variant& v : kVariants)
    if (coarse == v.coarse && homography == v.homography && segmentation == v.segmentation &&
        refinement == v.refinement && mid_window == v.mid_window)
      return v.name;
  return "";
}

NLOHMANN_JSON_SERIALIZE_ENUM(CoarseKind,
                             {{CoarseKind::kBase32, "base32"}, {CoarseKind::kBase8, "base8"}})
NLOHMANN_JSON_SERIALIZE_ENUM(RefinementKind, {{RefinementKind::kNone, "none"},
                                              {RefinementKind::kBasic, "basic"},
                                              {RefinementKind::kUni, "uni"}})
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(EtoConfig, coarse, homography, segmentation, refinement,
                                   in_channels, widths, blocks, d_model, heads, layers,
                                   dual_softmax_temperature, base8_threshold, m2_dim, m3_dim,
                                   corr_groups, corr_window, head_hidden, seg_dim, fine_window,
                                   basic_window, fine_heads, mid_window, seg_verify, peak_radius,
                                   coarse_threshold, fine_threshold)

nlohmann::json ToJson(const EtoConfig& c) { return c; }

EtoConfig ConfigFromJson(const nlohmann::json& j) {
  ETO_REQUIRE(j.is_object(), "model config must be a JSON object");
  const nlohmann::json reference = ToJson(EtoConfig{});
  for (const auto& [key, value] : j.items())
    ETO_REQUIRE(reference.contains(key), "model config: unknown key '{}'", key);
  nlohmann::json filled = j;
  for (const auto& [key, value] : kLaterKeys)
    if (!filled.contains(key)) filled[key] = value;
  for (const auto& [key, value] : reference.items())
    ETO_REQUIRE(filled.contains(key), "model config: missing key '{}'", key);
  // The enum mapping turns unknown strings into the first value: check them first.
  const auto one_of = [&](const char* key, std::initializer_list<const char*> names) {
    const auto& v = j.at(key);
    for (const char* n : names)
      if (v.is_string() && v.get<std::string>() == n) return;
    throw InvalidInput(fmt::format("model config: {} must be one of {}, got {}", key,
                                   fmt::join(names, ", "), v.dump()));
  };
  one_of("coarse", {"base32", "base8"});
  one_of("refinement", {"none", "basic", "uni"});
  EtoConfig c;
  try {
    c = filled.get<EtoConfig>();
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(fmt::format("model config: {}", e.what()));
  }
  c.Check();
  return c;
}

}  // namespace eto::model
