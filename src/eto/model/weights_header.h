// The header of a weights file (docs/WEIGHTS.md), read without building the network: what a
// program needs to identify a model (its tensors' checksum) and its inference settings.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>

#include "eto/model/inference_settings.h"

namespace eto::model {

inline constexpr char kWeightsMagic[8] = {'E', 'T', 'O', 'W', 'G', 'H', 'T', '\0'};
inline constexpr uint32_t kWeightsFormatVersion = 1;

struct WeightsHeader {
  nlohmann::json config;  // the network config (model::EtoConfig as JSON)
  std::string checksum;   // FNV-1a of the tensor data, 16 hex digits ("" for older files)
  // The settings the file's matcher uses unless a matcher overrides them.
  InferenceSettings Settings() const;
};

// Throws InvalidInput when the file is missing or is not a weights file of this version.
WeightsHeader ReadWeightsHeader(const std::string& path);

}  // namespace eto::model
