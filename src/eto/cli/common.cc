#include <fmt/ranges.h>

#include "eto/cli/commands.h"
#include "eto/matchers/factory.h"

namespace eto::cli {

void AddAlignmentFlags(CLI::App* cmd, PatchAlignmentOptions& o) {
  cmd->add_option("--align-radius", o.radius, "eto: patch alignment's patch radius (pixels)")
      ->capture_default_str();
  cmd->add_option("--align-max-shift", o.max_shift_px,
                  "eto: patch alignment moves a target at most this far (pixels)")
      ->capture_default_str();
  cmd->add_option("--align-min-texture", o.min_texture,
                  "eto: patches with less texture (smallest normalised gradient eigenvalue) keep "
                  "the network's target")
      ->capture_default_str();
  cmd->add_option("--align-min-contrast", o.min_contrast,
                  "eto: patches with a smaller intensity deviation (0-1 scale) keep the network's target")
      ->capture_default_str();
  cmd->add_option("--align-affine", o.affine,
                  "eto: 1: sample image 1's patch through the match's hypothesis; 0: unwarped")
      ->capture_default_str();
  cmd->add_option("--align-min-zncc", o.min_zncc,
                  "eto: drop matches whose aligned patches correlate less (ZNCC; -1: keep all)")
      ->capture_default_str();
  cmd->add_option("--align-step", o.sample_step,
                  "eto: patch alignment samples its patches every this many pixels (divides the radius)")
      ->capture_default_str();
  cmd->add_option("--align-iterations", o.iterations,
                  "eto: patch alignment's Gauss-Newton steps per match")
      ->capture_default_str();
  cmd->add_option("--align-blur", o.blur_sigma,
                  "eto: Gaussian smoothing of both images before patch alignment (sigma, pixels; 0: none)")
      ->capture_default_str();
  cmd->add_option("--align-estimate-affine", o.estimate_affine,
                  "eto: 1: estimate each patch's linear map with its shift (6 parameters, from the "
                  "hypothesis' map); 0: the shift alone")
      ->capture_default_str();
  cmd->add_option("--align-affine-damping", o.affine_damping,
                  "eto: with --align-estimate-affine 1, Levenberg damping of the linear map's entries")
      ->capture_default_str();
}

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
  cmd->add_flag("--align,!--no-align", flags.options.align_patches,
                "eto: patch alignment after the network (default: on; --no-align returns the "
                "network's own targets)");
  AddAlignmentFlags(cmd, flags.options.alignment);
  cmd->add_option("--coarse-threshold", flags.options.coarse_threshold,
                  "eto: coarse confidence threshold (default: the model's)");
  cmd->add_option("--fine-threshold", flags.options.fine_threshold,
                  "eto: fine confidence threshold (default: the model's)");
  cmd->add_option_function<std::string>(
         "--view-search",
         [&flags](const std::string& v) {
           flags.options.view_search.use = ParseStageUse(v, "--view-search");
         },
         "match image 0 also shrunk / turned when the first view's matches are not explained by "
         "a fundamental matrix: auto (eto does, the classical methods do not; the default), on "
         "(every method) or off");
  // A view list: parsed into the options, and giving one turns the search on.
  const auto add_view_list = [&](const char* name, auto& list, auto parse, const char* help) {
    cmd->add_option_function<std::string>(
        name,
        [&flags, &list, parse](const std::string& v) {
          list = parse(v);
          flags.options.view_search.use = StageUse::kOn;
        },
        help);
  };
  ViewSearchOptions& views = flags.options.view_search;
  add_view_list("--view-scales", views.scales, ViewSearchOptions::ParseScales,
                "view search: scale ratios to try, e.g. 1,0.5,2 (< 1 shrinks image 0, > 1 image "
                "1; default 1,0.5); giving them (or the rotations, tilts) turns the search on for "
                "any method");
  add_view_list("--view-rotations", views.rotations, ViewSearchOptions::ParseRotations,
                "view search: rotations of image 0 to try, degrees counter-clockwise, e.g. "
                "0,90,180,-90 (default 0,90,-90); the first view with enough fundamental-matrix "
                "inliers wins");
  add_view_list("--view-tilts", views.tilts, ViewSearchOptions::ParseTilts,
                "view search: simulated tilts to try, e.g. 1,2.5,0.4 (> 1 narrows image 0 to 1/t "
                "along each --view-tilt-directions, < 1 image 1 to t; default 1: none)");
  add_view_list("--view-tilt-directions", views.tilt_directions,
                ViewSearchOptions::ParseTiltDirections,
                "view search: directions the tilts narrow along, degrees counter-clockwise from x "
                "in [0, 180), e.g. 0,45,90,135 (ASIFT's; default 0: the width only)");
  cmd->add_option_function<std::string>(
         "--rewarp",
         [&flags](const std::string& v) { flags.options.rewarp.use = ParseStageUse(v, "--rewarp"); },
         "match again with image 0 warped into near alignment by the first pass's homography, "
         "for pairs it bends by at least --rewarp-min-distortion: auto (eto does, the classical "
         "methods do not; the default), on (every method) or off");
  cmd->add_option("--rewarp-min-distortion", flags.options.rewarp.min_distortion,
                  "rewarp: only pairs whose homography moves image 0's corners this far from a "
                  "translation (fraction of its diagonal; 0: every pair)")
      ->capture_default_str();
  cmd->add_option("--rewarp-compare-px", flags.options.rewarp.compare_px,
                  "rewarp: the second pass is kept when a fundamental matrix at this threshold "
                  "(px) explains more of its matches than of the first pass's")
      ->capture_default_str();
  cmd->add_option("--rewarp-planar-share", flags.options.rewarp.planar_share,
                  "rewarp: --rewarp-compare-px applies to pairs whose homography explains at "
                  "least this share of the first pass's matches; the others compare at 3 px (the "
                  "homography's threshold)")
      ->capture_default_str();
  cmd->add_option("--peak-radius", flags.options.peak_radius,
                  "eto: refined target = soft-argmax over the window cells within this many "
                  "cells of the peak; 0: the whole window (default: the model's)");
}

void AddResizeFlag(CLI::App* cmd, MatcherFlags& flags) {
  cmd->add_option("--resize", flags.resize,
                  "resize before matching: none, 640 (longer side), max:1600 (only shrink), "
                  "640x480; matches are always in original pixels")
      ->capture_default_str();
}

MatcherOptions MatcherFromFlags(const MatcherFlags& flags) {
  MatcherOptions o = flags.options;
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
