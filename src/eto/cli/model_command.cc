// eto model init --preset NAME [--variant NAME] [--seed N] --out FILE
// eto model info FILE
#include <fmt/format.h>

#include <memory>

#include "eto/cli/commands.h"
#include "eto/model/weights.h"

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
  fmt::print("wrote {} ({} variant, {} preset, {} parameters, random weights)\n", a.out,
             a.variant, a.preset, model::CountParameters(*network));
}

void RunInfo(const std::string& path) {
  nlohmann::json meta;
  model::EtoNetwork network = model::LoadWeights(path, &meta);
  fmt::print("{}\nvariant: {}\nparameters: {}\nconfig: {}\nmeta: {}\n", path,
             network->config().VariantName(), model::CountParameters(*network),
             ToJson(network->config()).dump(), meta.dump());
}

}  // namespace

void AddModelCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("model", "Create or inspect weights files");
  cmd->require_subcommand(1);
  auto init = std::make_shared<InitArgs>();
  CLI::App* ic = cmd->add_subcommand("init", "Write a randomly initialised network");
  ic->add_option("--preset", init->preset, "sizes: paper, small, tiny")->capture_default_str();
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
}

}  // namespace eto::cli
