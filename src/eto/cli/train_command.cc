// eto train --config FILE --out DIR [--resume] [--stop-after N]
// eto export CHECKPOINT --out FILE
#include <fmt/format.h>

#include <memory>

#include "eto/cli/commands.h"
#include "eto/train/trainer.h"

namespace eto::cli {

namespace {

struct TrainArgs {
  std::string config, out;
  bool resume = false, quiet = false;
  int stop_after = 0;
  train::DistributedOptions distributed;
};

void RunTrain(const TrainArgs& a) {
  const train::TrainConfig config = train::LoadTrainConfig(a.config);
  const train::TrainSummary s = train::Train(config, a.out, a.resume, !a.quiet, a.stop_after, a.distributed);
  fmt::print("trained to step {} of {} in {:.0f} s; last loss {:.4f}; checkpoint in {}/checkpoint\n",
             s.steps_done, config.steps, s.seconds, s.last_loss, a.out);
  if (!s.last_validation.is_null()) fmt::print("validation: {}\n", s.last_validation.dump());
}

}  // namespace

void AddTrainCommand(CLI::App& app) {
  auto a = std::make_shared<TrainArgs>();
  CLI::App* cmd = app.add_subcommand("train", "Train the ETO network from a recipe");
  cmd->add_option("--config,-c", a->config, "recipe (JSON), e.g. recipes/cpu-coarse.json")->required();
  cmd->add_option("--out,-o", a->out, "output folder: log, checkpoints, best model")->required();
  cmd->add_flag("--resume", a->resume, "continue from OUT/checkpoint exactly where it stopped");
  cmd->add_option("--stop-after", a->stop_after,
                  "stop (with a checkpoint) after this many steps of this run");
  cmd->add_flag("--quiet,-q", a->quiet, "no progress bar");
  cmd->add_option("--world-size", a->distributed.world_size,
                  "data-parallel processes (each launched with its own --rank and --out)")
      ->capture_default_str();
  cmd->add_option("--rank", a->distributed.rank, "this process's rank in [0, world-size)")
      ->capture_default_str();
  cmd->add_option("--master-addr", a->distributed.master_addr, "rank 0's address")
      ->capture_default_str();
  cmd->add_option("--master-port", a->distributed.master_port, "rendezvous port on rank 0")
      ->capture_default_str();
  cmd->callback([a] { RunTrain(*a); });

  auto e = std::make_shared<std::pair<std::string, std::string>>();
  CLI::App* ex = app.add_subcommand("export", "Write a checkpoint's inference weights file");
  ex->add_option("checkpoint", e->first, "checkpoint folder, or a training output folder")->required();
  ex->add_option("--out,-o", e->second, "weights file to write")->required();
  ex->callback([e] {
    train::ExportCheckpoint(e->first, e->second);
    fmt::print("wrote {}\n", e->second);
  });
}

}  // namespace eto::cli
