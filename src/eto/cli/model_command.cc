// eto model init --network NAME [--variant NAME] [--seed N] --out FILE
// eto model info FILE
// eto model set FILE --set KEY=VALUE... [--out FILE2]
// eto model graft BASE --from DONOR --modules NAME[,NAME...] --out FILE
#include <fmt/format.h>

#include <memory>

#include "eto/cli/commands.h"
#include "eto/model/weights.h"
#include "eto/util/check.h"

namespace eto::cli {

namespace {

struct InitArgs {
  std::string preset = "small", variant = "full", out;
  uint64_t seed = 0;
};

void RunInit(const InitArgs& a) {
  model::EtoConfig config = model::EtoConfig::Preset(a.preset);
  config.ApplyVariant(a.variant);
  torch::manual_seed(a.seed);
  model::EtoNetwork network(config);
  model::SaveWeights(a.out, network,
                     {{"trained", false},
                      {"note", "randomly initialised by `eto model init`"},
                      {"preset", a.preset},
                      {"seed", a.seed}});
  fmt::print("wrote {} ({} variant, {} preset, {} parameters, random weights)\n", a.out, a.variant,
             a.preset, model::CountParameters(*network));
}

void RunInfo(const std::string& path) {
  nlohmann::json meta;
  model::EtoNetwork network = model::LoadWeights(path, &meta);
  fmt::print("{}\nvariant: {}\nparameters: {}\nconfig: {}\nmeta: {}\n", path,
             network->config().VariantName(), model::CountParameters(*network),
             ToJson(network->config()).dump(), meta.dump());
}

struct SetArgs {
  std::string file, out;
  std::vector<std::string> sets;
};

// The inference settings a model file's matcher uses by default (chosen on held-apart
// validation pairs with `eto validate --set ...`): thresholds, the segmentation's scoring and
// the refinement's soft-argmax; the tensors are copied unchanged.
void RunSet(const SetArgs& a) {
  const model::InferenceSettings settings = InferenceFromAssignments(a.sets);
  ETO_REQUIRE(!settings.Empty(), "give at least one --set KEY=VALUE ({})",
              model::InferenceSettingNames());
  nlohmann::json meta;
  model::EtoNetwork network = model::LoadWeights(a.file, &meta);
  network->Apply(settings);
  const std::string out = a.out.empty() ? a.file : a.out;
  model::SaveWeights(out, network, meta);
  fmt::print("wrote {}: coarse_threshold {}, fine_threshold {}, seg_verify {}, peak_radius {}\n",
             out, network->config().coarse_threshold, network->config().fine_threshold,
             network->config().seg_verify, network->config().peak_radius);
}

struct GraftArgs {
  std::string base, donor, out;
  std::vector<std::string> modules;
};

// BASE's network and settings with the named top-level modules' tensors taken from DONOR (a
// file of the same architecture): to see which trained part makes a difference between two
// runs of one network (e.g. a fine-stage run's segmentation against its refinements).
void RunGraft(const GraftArgs& a) {
  nlohmann::json meta;
  model::EtoNetwork network = model::LoadWeights(a.base, &meta);
  const auto grafted = model::ModuleFilter(network, a.modules, "--modules (" + a.base + ")");
  const auto lacking = model::InitFromWeights(a.donor, network, grafted);
  ETO_REQUIRE(lacking.empty(), "'{}' lacks {} tensor(s) of the grafted modules ({}, ...)", a.donor,
              lacking.size(), lacking.empty() ? "" : lacking.front());
  meta["grafted"] = {{"from", a.donor}, {"modules", a.modules}};
  model::SaveWeights(a.out, network, meta);
  fmt::print("wrote {}: {} with {} from {}\n", a.out, a.base, fmt::join(a.modules, ", "), a.donor);
}

}  // namespace

void AddInferenceSetFlag(CLI::App* cmd, std::vector<std::string>& assignments) {
  cmd->add_option("--set", assignments,
                  "KEY=VALUE, repeatable; keys: " + model::InferenceSettingNames())
      ->allow_extra_args(false);
}

model::InferenceSettings InferenceFromAssignments(const std::vector<std::string>& assignments) {
  model::InferenceSettings settings;
  for (const auto& assignment : assignments) {
    const auto [key, value] = model::SplitAssignment(assignment);
    const bool known = model::SetInferenceSetting(settings, key, value);
    ETO_REQUIRE(known, "'{}' is not an inference setting of a model file", key);
  }
  return settings;
}

void AddModelCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("model", "Create or inspect weights files");
  cmd->require_subcommand(1);
  auto init = std::make_shared<InitArgs>();
  CLI::App* ic = cmd->add_subcommand("init", "Write a randomly initialised network");
  ic->add_option("--network", init->preset, "network sizes: paper, small, tiny")
      ->capture_default_str();
  ic->add_option("--variant", init->variant,
                 "full, uni-noseg, basic, base32-h, base32-noh, base8, base8-basic")
      ->capture_default_str();
  ic->add_option("--seed", init->seed, "random seed")->capture_default_str();
  ic->add_option("--out,-o", init->out, "weights file to write")->required();
  ic->callback([init] { RunInit(*init); });

  auto path = std::make_shared<std::string>();
  CLI::App* nc = cmd->add_subcommand("info", "Print a weights file's config and metadata");
  nc->add_option("file", *path, "weights file")->required();
  nc->callback([path] { RunInfo(*path); });

  auto st = std::make_shared<SetArgs>();
  CLI::App* tc = cmd->add_subcommand(
      "set",
      "Set a weights file's inference settings: thresholds, segmentation scoring, "
      "refinement soft-argmax (tensors unchanged)");
  tc->add_option("file", st->file, "weights file")->required();
  AddInferenceSetFlag(tc, st->sets);
  tc->add_option("--out,-o", st->out, "write here instead of replacing FILE");
  tc->callback([st] { RunSet(*st); });

  auto gr = std::make_shared<GraftArgs>();
  CLI::App* gc = cmd->add_subcommand(
      "graft", "Write BASE with some modules' tensors taken from DONOR (same architecture)");
  gc->add_option("base", gr->base, "weights file giving the network, settings and other tensors")
      ->required();
  gc->add_option("--from", gr->donor, "weights file giving the grafted modules' tensors")
      ->required();
  gc->add_option("--modules", gr->modules,
                 "modules to take from DONOR: top-level (segmentation,refine_mid) or dotted paths "
                 "inside one (decoder.up4)")
      ->required()
      ->delimiter(',');
  gc->add_option("--out,-o", gr->out, "weights file to write")->required();
  gc->callback([gr] { RunGraft(*gr); });
}

}  // namespace eto::cli
