// The inference weights file: one self-describing file holding the format version, the
// network config and every tensor.
//
// Layout (little-endian):
//   bytes 0..7    magic "ETOWGHT\0"
//   bytes 8..11   uint32 format version (kWeightsFormatVersion)
//   bytes 12..19  uint64 length L of the JSON header
//   bytes 20..    JSON header: {"config": {...}, "meta": {...}, "tensors": [{"name",
//                 "dtype": "f32"|"i64", "shape": [...], "offset", "nbytes"}, ...]}
//   then the tensor data; offsets count from the end of the header.
// Python reads it with numpy alone (see docs/WEIGHTS.md).
#pragma once

#include <nlohmann/json.hpp>

#include <functional>
#include <string>
#include <vector>

#include "eto/model/network.h"
#include "eto/model/weights_header.h"

namespace eto::model {

// Writes every parameter and buffer of `network` with its config (atomically).
void SaveWeights(const std::string& path, EtoNetwork& network, const nlohmann::json& meta = {});

// Builds the network the file describes and loads its tensors. Throws InvalidInput when the
// file is missing, truncated, corrupt, of another format version, or when its tensors do not
// match the config's network (naming every missing, unexpected or mis-shaped tensor).
EtoNetwork LoadWeights(const std::string& path, nlohmann::json* meta = nullptr);

// Loads the file's tensors into an existing network of the same config.
void LoadWeightsInto(const std::string& path, EtoNetwork& network);
// Selects tensors by name (e.g. the coarse part of a network).
using TensorFilter = std::function<bool(const std::string& name)>;
// Accepts the tensors of the named modules of `network`: its children (backbone, project,
// ..., refine_mid) or, with a dotted path, a module inside one (decoder.up4). A name the
// network lacks is InvalidInput, the message starting with `what` (where the names came from)
// and listing the network's top-level modules.
TensorFilter ModuleFilter(EtoNetwork& network, const std::vector<std::string>& modules,
                          const std::string& what);

// Starts training from a file made for a smaller network: every tensor of the file must exist
// in `network` with the same shape (InvalidInput otherwise); the network's tensors that the
// file lacks keep their values and are returned by name. With `only`, just the tensors it
// accepts take part, on both sides: the file's others are skipped, the network's keep their
// values (and are not returned).
std::vector<std::string> InitFromWeights(const std::string& path, EtoNetwork& network,
                                         const TensorFilter& only = nullptr);

// The config stored in a weights file (reads only the header).
EtoConfig ReadWeightsConfig(const std::string& path);

}  // namespace eto::model
