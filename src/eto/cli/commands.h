// The subcommands of the `eto` program. Each Add*Command registers its options on the
// CLI11 app and a callback that runs it; the callback throws eto::InvalidInput on bad input.
#pragma once

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

#include "eto/model/inference_settings.h"
#ifdef ETO_WITH_OPENCV
#include "eto/matching/matcher.h"
#endif

namespace eto::cli {

// The commands of the torch-only build (no OpenCV: the GPU machine's build).
void AddModelCommand(CLI::App& app);
void AddBenchCommand(CLI::App& app);
void AddTrainCommand(CLI::App& app);

// `--set KEY=VALUE` (repeatable) for the model's inference settings only
// (eto/model/inference_settings.h): `eto model set`, `eto bench`.
void AddInferenceSetFlag(CLI::App* cmd, std::vector<std::string>& assignments);
model::InferenceSettings InferenceFromAssignments(const std::vector<std::string>& assignments);

#ifdef ETO_WITH_OPENCV
// Flags shared by every command that creates a matcher: --method, --preset, --model,
// --device, --dtype, --set KEY=VALUE, --config FILE and --help-all (every key). The options
// are the preset's, then the named flags, then the config file, then each --set in order.
struct MatcherFlags {
  std::string method = "eto", preset = "default", model, device = "cpu", dtype = "f32";
  std::vector<std::string> sets;
  std::string config;
  // The command's own settings on top of the preset, before --config and --set.
  std::vector<std::string> command_sets;
  // --time-budget-ms (< 0: the preset's, which is no limit).
  double time_budget_ms = -1;
  // The text of --resize (AddResizeFlag; empty: the preset's).
  std::string resize;
};

// Adds the matcher flags to `cmd`; `methods_help` explains what --method accepts there.
void AddMatcherFlags(CLI::App* cmd, MatcherFlags& flags, const std::string& methods_help);
// Adds --resize (its text goes to flags.resize; set flags.resize to the default first).
void AddResizeFlag(CLI::App* cmd, MatcherFlags& flags);
// The options the flags describe, checked (throws InvalidInput).
MatcherOptions MatcherFromFlags(const MatcherFlags& flags);

void AddMatchCommand(CLI::App& app);
void AddEvalCommand(CLI::App& app);
void AddMethodsCommand(CLI::App& app);
void AddPlotCommand(CLI::App& app);
void AddMatchPairsCommand(CLI::App& app);
// eto pack-photos: a folder of photos into a photo pack (eto/data/homography_pairs.h).
void AddPackPhotosCommand(CLI::App& app);
// eto sample-pairs: a recipe's synthetic pairs with their ground truth, as PNGs.
void AddSamplePairsCommand(CLI::App& app);
// eto render-rooms: generated rooms with depth and poses (eto/data/room_scenes.h).
void AddRenderRoomsCommand(CLI::App& app);
#endif

}  // namespace eto::cli
