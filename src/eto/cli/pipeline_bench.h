// `eto bench --pipeline PAIRS`: the matching pipeline from files to an estimate, timed per
// pair over a pair list, per method and eto preset, with per-stage times (docs/PIPELINE.md).
#pragma once

#include <string>

#include "eto/cli/commands.h"

namespace eto::cli {

struct PipelineBenchArgs {
  std::string pairs, images, json;
  std::string methods = "eto,sift", presets = "fast,default,accurate,pose";
  int warmup = 1, limit = 0;
  // --model, --dtype, --device, --set, --config and --resize apply to every configuration;
  // the method and preset come from the lists.
  MatcherFlags matcher;
};

// Prints the table (median and 90th-percentile ms per pair, the same of the Match() call
// alone, mean ms per stage, network passes per pair) and writes --json.
void RunPipelineBench(const PipelineBenchArgs& args);

}  // namespace eto::cli
