#include "eto/model/weights_header.h"

#include <fmt/format.h>

#include "eto/util/check.h"
#include "eto/util/framed_file.h"
#include "eto/util/fs.h"

namespace eto::model {

InferenceSettings WeightsHeader::Settings() const {
  InferenceSettings s;
  try {
    const bool base8 = config.value("coarse", std::string("base32")) == "base8";
    s.coarse_threshold = config.at(base8 ? "base8_threshold" : "coarse_threshold").get<float>();
    s.fine_threshold = config.at("fine_threshold").get<float>();
    s.peak_radius = config.value("peak_radius", 0);
    s.seg_verify = config.value("seg_verify", false);
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(fmt::format("weights header: the config lacks a setting ({})", e.what()));
  }
  return s;
}

WeightsHeader ReadWeightsHeader(const std::string& path) {
  const std::string bytes = ReadFile(path, "weights file");
  const Frame frame = ParseFrame(bytes, kWeightsMagic, kWeightsFormatVersion, "weights file", path);
  WeightsHeader h;
  try {
    const nlohmann::json j = nlohmann::json::parse(frame.header);
    h.config = j.at("config");
    if (j.contains("data_fnv1a") && j["data_fnv1a"].is_string())
      h.checksum = j["data_fnv1a"].get<std::string>();
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(fmt::format("weights file '{}' is not usable: its header is not valid ({})",
                                   path, e.what()));
  }
  return h;
}

}  // namespace eto::model
