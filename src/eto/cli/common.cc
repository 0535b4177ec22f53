#include <fmt/ranges.h>

#include <filesystem>

#include "eto/cli/commands.h"
#include "eto/matchers/factory.h"

namespace eto::cli {

void AddMatcherFlags(CLI::App* cmd, MatcherFlags& flags, const std::string& methods_help) {
  cmd->add_option("--method,-m", flags.options.method,
                  fmt::format("{} ({})", methods_help, fmt::join(MatcherNames(), ", ")))
      ->capture_default_str();
  cmd->add_option("--max-features", flags.options.max_features,
                  "classical methods: features per image")
      ->capture_default_str();
  cmd->add_option("--ratio", flags.options.ratio, "SIFT/AKAZE ratio test threshold")
      ->capture_default_str();
  cmd->add_option("--orb-ratio", flags.options.orb_ratio, "ORB ratio test threshold")
      ->capture_default_str();
  cmd->add_flag("!--no-cross-check", flags.options.cross_check,
                "keep matches that are not mutual nearest neighbours");
  cmd->add_option("--model", flags.options.model_path,
                  fmt::format("eto: weights file (default: the shipped model, {})", DefaultModelPath()));
  cmd->add_option("--device", flags.options.device, "eto: cpu, cuda or cuda:N")
      ->capture_default_str();
  cmd->add_option("--dtype", flags.options.dtype, "eto: f32 or bf16")->capture_default_str();
  cmd->add_option("--coarse-threshold", flags.options.coarse_threshold,
                  "eto: coarse confidence threshold (default: the model's)");
  cmd->add_option("--fine-threshold", flags.options.fine_threshold,
                  "eto: fine confidence threshold (default: the model's)");
}

void AddResizeFlag(CLI::App* cmd, MatcherFlags& flags) {
  cmd->add_option("--resize", flags.resize,
                  "resize before matching: none, 640 (longer side), max:1600 (only shrink), "
                  "640x480; matches are always in original pixels")
      ->capture_default_str();
}

std::string DefaultModelPath() {
  // An installed eto: <prefix>/bin/eto beside <prefix>/<datadir>/eto/model.etow.
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const auto installed =
        exe.parent_path().parent_path() / ETO_INSTALL_DATADIR / "eto" / "model.etow";
    if (std::filesystem::exists(installed, ec)) return installed.string();
  }
  return ETO_DEFAULT_MODEL;  // the source tree's shipped model
}

MatcherOptions MatcherFromFlags(const MatcherFlags& flags) {
  MatcherOptions o = flags.options;
  if (o.model_path.empty()) o.model_path = DefaultModelPath();
  if (!flags.resize.empty()) o.resize = ResizeOptions::Parse(flags.resize);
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
