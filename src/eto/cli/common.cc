#include <fmt/ranges.h>

#include "eto/cli/commands.h"
#include "eto/matching/factory.h"
#include "eto/matching/settings.h"
#include "eto/util/fs.h"

namespace eto::cli {

void AddMatcherFlags(CLI::App* cmd, MatcherFlags& flags, const std::string& methods_help) {
  cmd->add_option("--method,-m", flags.method,
                  fmt::format("{} ({})", methods_help, fmt::join(MatcherNames(), ", ")))
      ->capture_default_str();
  std::vector<std::string> presets;
  for (const auto& p : MatcherPresets()) presets.push_back(p.name);
  const std::string own =
      flags.command_sets.empty()
          ? ""
          : fmt::format("; this command sets {} on top of it, before --config and --set",
                        fmt::join(flags.command_sets, " "));
  cmd->add_option("--preset", flags.preset,
                  fmt::format("pipeline preset: {} (`--help-all` says what each runs){}",
                              fmt::join(presets, ", "), own))
      ->capture_default_str();
  cmd->add_option(
      "--model", flags.model,
      fmt::format("eto: weights file (default: the shipped model, {})", DefaultModelPath()));
  cmd->add_option("--device", flags.device, "eto: cpu, cuda or cuda:N")->capture_default_str();
  cmd->add_option("--dtype", flags.dtype, "eto: f32 or bf16")->capture_default_str();
  cmd->add_option("--time-budget-ms", flags.time_budget_ms,
                  "milliseconds a pair may take: the view search and the rewarp stop when their "
                  "next pass would not fit, and the best pass found is kept (the first pass "
                  "always runs; default: no limit)")
      ->check(CLI::Range(0.0, 1e7));
  cmd->add_option("--set", flags.sets,
                  "KEY=VALUE: one setting of the pipeline on top of the preset, repeatable "
                  "(e.g. --set fine_threshold=0.1 --set view_search=off; `--help-all` lists them)")
      ->take_all()
      ->allow_extra_args(false);
  cmd->add_option("--config", flags.config,
                  "JSON file of settings, {\"KEY\": value, ...}, applied before --set");
  cmd->add_flag_callback(
      "--help-all",
      [cmd] {
        fmt::print("{}\n{}", cmd->help(), DescribeMatcherSettings(MatcherOptions{}));
        throw CLI::Success();
      },
      "this help, every setting --set takes (with its default) and the presets");
}

void AddResizeFlag(CLI::App* cmd, MatcherFlags& flags) {
  cmd->add_option("--resize", flags.resize,
                  "resize before matching: none, 640 (longer side), max:1600 (only shrink), "
                  "640x480; matches are always in original pixels")
      ->capture_default_str();
}

MatcherOptions MatcherFromFlags(const MatcherFlags& flags) {
  MatcherOptions o = MatcherOptions::FromPreset(flags.preset);
  o.method = flags.method;
  if (!flags.model.empty()) o.model_path = flags.model;
  o.device = flags.device;
  o.dtype = flags.dtype;
  if (!flags.resize.empty()) o.resize = ResizeOptions::Parse(flags.resize);
  if (flags.time_budget_ms >= 0) o.time_budget_ms = flags.time_budget_ms;
  for (const auto& assignment : flags.command_sets) ApplyMatcherSetting(o, assignment);
  if (!flags.config.empty())
    ApplyMatcherSettingsJson(o, ReadFile(flags.config, "settings file"),
                             fmt::format("settings file '{}'", flags.config));
  for (const auto& assignment : flags.sets) ApplyMatcherSetting(o, assignment);
  o.Check();
  return o;
}

void AddMethodsCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("methods", "List the matching methods");
  cmd->callback([] {
    for (const auto& name : MatcherNames())
      fmt::print("{:<10} {}\n", name, MatcherDescription(name));
  });
}

}  // namespace eto::cli
