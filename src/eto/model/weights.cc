#include "eto/model/weights.h"

#include <fmt/ranges.h>

#include <algorithm>
#include <cstring>
#include <set>

#include "eto/util/check.h"
#include "eto/util/framed_file.h"
#include "eto/util/fs.h"
#include "eto/util/hash.h"

namespace eto::model {

namespace {

// All parameters and buffers by name.
std::vector<std::pair<std::string, torch::Tensor>> NamedTensors(torch::nn::Module& m) {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& p : m.named_parameters()) out.emplace_back(p.key(), p.value());
  for (const auto& b : m.named_buffers()) out.emplace_back(b.key(), b.value());
  return out;
}

struct Parsed {
  nlohmann::json header;
  std::string bytes;
  size_t data_start = 0;
};

Parsed Parse(const std::string& path, bool header_only) {
  Parsed p;
  p.bytes = ReadFile(path, "weights file");
  const auto bad = [&](const std::string& why) {
    return InvalidInput(fmt::format("weights file '{}' is not usable: {}", path, why));
  };
  const Frame frame =
      ParseFrame(p.bytes, kWeightsMagic, kWeightsFormatVersion, "weights file", path);
  try {
    p.header = nlohmann::json::parse(frame.header);
  } catch (const nlohmann::json::exception& e) {
    throw bad(fmt::format("the header is not valid JSON ({})", e.what()));
  }
  if (!p.header.is_object() || !p.header.contains("config") || !p.header.contains("tensors") ||
      !p.header["tensors"].is_array())
    throw bad("the header lacks 'config' or 'tensors'");
  p.data_start = frame.data_start;
  // Files written since the checksum was added carry one over the tensor data: a flipped
  // bit anywhere in the weights is reported instead of silently giving a different model.
  if (!header_only && p.header.contains("data_fnv1a")) {
    const std::string want =
        p.header["data_fnv1a"].is_string() ? p.header["data_fnv1a"].get<std::string>() : "";
    const std::string got =
        fmt::format("{:016x}", Fnv1a(p.bytes.data() + p.data_start, p.bytes.size() - p.data_start));
    if (want != got)
      throw bad("the tensor data does not match its checksum (the file is corrupt or truncated)");
  }
  if (header_only) p.bytes.clear();
  return p;
}

EtoConfig ConfigOf(const Parsed& p, const std::string& path) {
  try {
    return ConfigFromJson(p.header["config"]);
  } catch (const InvalidInput& e) {
    throw InvalidInput(fmt::format("weights file '{}': {}", path, e.what()));
  }
}

// Copies the file's tensors into the network; returns the network's tensors the file lacks,
// which are errors unless allow_missing.
// `only` (when set) restricts both sides to the tensors it accepts.
std::vector<std::string> Fill(const Parsed& p, const std::string& path, EtoNetwork& network,
                              bool allow_missing = false, const TensorFilter& only = nullptr) {
  std::map<std::string, torch::Tensor> wanted;
  for (auto& [name, t] : NamedTensors(*network))
    if (!only || only(name)) wanted[name] = t;
  std::vector<std::string> problems;
  std::set<std::string> seen;
  const size_t data_size = p.bytes.size() - p.data_start;
  torch::NoGradGuard no_grad;
  for (const auto& entry : p.header["tensors"]) {
    try {
      const std::string name = entry.at("name");
      const std::string dtype = entry.at("dtype");
      const std::vector<int64_t> shape = entry.at("shape");
      const uint64_t offset = entry.at("offset"), nbytes = entry.at("nbytes");
      if (only && !only(name)) continue;
      seen.insert(name);
      const auto it = wanted.find(name);
      if (it == wanted.end()) {
        problems.push_back(fmt::format("unexpected tensor '{}'", name));
        continue;
      }
      torch::Tensor& target = it->second;
      if (target.sizes() != torch::IntArrayRef(shape)) {
        problems.push_back(fmt::format("'{}' has shape [{}] in the file, the network expects [{}]",
                                       name, fmt::join(shape, ", "),
                                       fmt::join(target.sizes(), ", ")));
        continue;
      }
      const auto type = dtype == "f32"   ? torch::kFloat
                        : dtype == "i64" ? torch::kLong
                                         : torch::kByte;
      const size_t elem = dtype == "f32" ? 4 : dtype == "i64" ? 8 : 0;
      if (elem == 0 || nbytes != elem * static_cast<uint64_t>(target.numel()) ||
          offset > data_size || nbytes > data_size - offset) {
        problems.push_back(
            fmt::format("'{}' has a bad dtype, size or offset (file truncated?)", name));
        continue;
      }
      auto src = torch::from_blob(const_cast<char*>(p.bytes.data() + p.data_start + offset), shape,
                                  torch::TensorOptions().dtype(type));
      if (type == torch::kFloat && !torch::isfinite(src).all().item<bool>()) {
        problems.push_back(fmt::format("'{}' contains NaN or infinite values", name));
        continue;
      }
      target.copy_(src.to(target.dtype()));
    } catch (const nlohmann::json::exception& e) {
      problems.push_back(fmt::format("a tensor entry is malformed ({})", e.what()));
    }
  }
  std::vector<std::string> missing;
  for (const auto& [name, t] : wanted)
    if (!seen.count(name)) missing.push_back(name);
  if (!allow_missing)
    for (const auto& name : missing) problems.push_back(fmt::format("missing tensor '{}'", name));
  if (!problems.empty()) {
    const size_t shown = std::min<size_t>(problems.size(), 12);
    throw InvalidInput(
        fmt::format("weights file '{}' does not match its network config ({} problem{}): {}{}",
                    path, problems.size(), problems.size() == 1 ? "" : "s",
                    fmt::join(problems.begin(), problems.begin() + shown, "; "),
                    shown < problems.size() ? "; ..." : ""));
  }
  return missing;
}

}  // namespace

void SaveWeights(const std::string& path, EtoNetwork& network, const nlohmann::json& meta) {
  nlohmann::json tensors = nlohmann::json::array();
  std::string data;
  for (auto& [name, t] : NamedTensors(*network)) {
    const bool is_long = t.scalar_type() == torch::kLong;
    const auto c =
        (is_long ? t.to(torch::kLong) : t.to(torch::kFloat)).to(torch::kCPU).contiguous();
    const size_t nbytes = c.numel() * c.element_size();
    tensors.push_back({{"name", name},
                       {"dtype", is_long ? "i64" : "f32"},
                       {"shape", c.sizes().vec()},
                       {"offset", data.size()},
                       {"nbytes", nbytes}});
    data.append(static_cast<const char*>(c.data_ptr()), nbytes);
  }
  const std::string header =
      nlohmann::json{{"config", ToJson(network->config())},
                     {"meta", meta.is_null() ? nlohmann::json::object() : meta},
                     {"tensors", tensors},
                     {"data_fnv1a", fmt::format("{:016x}", Fnv1a(data.data(), data.size()))}}
          .dump();
  WriteFileAtomic(path, FrameFile(kWeightsMagic, kWeightsFormatVersion, header, data));
}

EtoNetwork LoadWeights(const std::string& path, nlohmann::json* meta) {
  const Parsed p = Parse(path, false);
  EtoNetwork network(ConfigOf(p, path));
  Fill(p, path, network);
  if (meta) *meta = p.header.value("meta", nlohmann::json::object());
  return network;
}

void LoadWeightsInto(const std::string& path, EtoNetwork& network) {
  const Parsed p = Parse(path, false);
  const EtoConfig file_config = ConfigOf(p, path);
  ETO_REQUIRE(ToJson(file_config) == ToJson(network->config()),
              "weights file '{}' was made for another network config: {}", path,
              ToJson(file_config).dump());
  Fill(p, path, network);
}

TensorFilter ModuleFilter(EtoNetwork& network, const std::vector<std::string>& modules,
                          const std::string& what) {
  std::vector<std::string> names, children;
  for (const auto& module : network->named_modules("", /*include_self=*/false))
    names.push_back(module.key());
  for (const auto& child : network->named_children()) children.push_back(child.key());
  for (const auto& m : modules)
    ETO_REQUIRE(std::find(names.begin(), names.end(), m) != names.end(),
                "{}: '{}' is not a module of the network; its modules are: {} (and the modules "
                "inside them, as decoder.up4)",
                what, m, fmt::join(children, ", "));
  return [modules](const std::string& tensor) {
    for (const auto& m : modules)
      if (tensor.rfind(m + ".", 0) == 0) return true;
    return false;
  };
}

std::vector<std::string> InitFromWeights(const std::string& path, EtoNetwork& network,
                                         const TensorFilter& only) {
  return Fill(Parse(path, false), path, network, true, only);
}

EtoConfig ReadWeightsConfig(const std::string& path) {
  const Parsed p = Parse(path, true);
  return ConfigOf(p, path);
}

}  // namespace eto::model
