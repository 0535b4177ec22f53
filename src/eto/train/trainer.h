// The training loop: AdamW, warm-up + cosine learning rate, the paper's two stages (or end
// to end), gradient clipping, periodic validation on synthetic pairs from held-apart photos,
// a JSONL log, atomic checkpoints and exact resumption.
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "eto/data/homography_pairs.h"
#include "eto/model/config.h"
#include "eto/train/distributed.h"
#include "eto/train/losses.h"
#ifdef ETO_WITH_OPENCV
#include "eto/matching/patch_alignment.h"
#endif

namespace eto::train {

struct TrainConfig {
  // Network: a preset's sizes with a variant, or start from a weights file (`init`, e.g. the
  // export of a coarse stage for the fine stage).
  std::string preset = "small";
  std::string variant = "full";
  std::string init;
  // Optional: a weights file whose coarse part (backbone, projection, transformer, hypothesis
  // head) replaces the one `init` brings, e.g. a newer coarse stage under a fine stage's
  // trained decoder and refinements. Its coarse part must have the recipe network's shapes.
  std::string init_coarse;
  // The network's segmentation scoring (model::EtoConfig::seg_verify): true scores each
  // candidate against image 1's M2 features, and L_s then trains those features.
  bool seg_verify = false;
  // Data: a folder of photos; every n-th photo is held apart for validation.
  std::string photos = "../shared/data/train";
  int validation_every = 20;
  int cache_side = 480;
  data::PairOptions pairs;
  // Optional real pairs with depth + pose (eto/data/depth_pairs.h): when `depth_pairs` is
  // set, training batches come from them (validation still uses synthetic pairs from
  // `photos`). depth_layout: "scannet" or "megadepth".
  std::string depth_layout = "scannet", depth_root, depth_pairs;
  // With depth_pairs: the share of steps whose batch comes from them, in (0, 1]; the other
  // steps train on homography pairs from `photos` (steps are assigned evenly: step s is a
  // depth step when floor((s + 1) * share) > floor(s * share)).
  double depth_share = 1.0;
  // With depth_pairs: which list entries a depth step loads. "step": entries step * batch + k
  // (modulo the list's size, in list order: a share below 1 skips the entries of the other
  // steps, and a list joined from parts is met part after part). "shuffled": the n-th depth
  // batch takes the next batch_size entries of a seeded permutation of the list, drawn anew
  // for every pass over it (each entry once per pass, parts interleaved).
  std::string depth_order = "step";
  // With depth_pairs: in-plane rotation and zoom of their image 1 (data::ViewAugmentOptions;
  // probability 0: none).
  data::ViewAugmentOptions depth_views;
  // Optimisation.
  std::string stage = "coarse";  // coarse, fine, end2end
  // Top-level modules (model::EtoNetwork's children, e.g. "segmentation") kept as they are:
  // no gradient, BatchNorm statistics frozen. Adds to the fine stage's frozen coarse part.
  std::vector<std::string> freeze;
  int batch_size = 4;
  int steps = 2000;
  double lr = 3e-4;
  double weight_decay = 1e-2;
  int warmup_steps = 100;
  double min_lr_ratio = 0.05;  // cosine decays to lr * this
  double clip_grad = 1.0;      // max gradient norm (0: off)
  LossOptions loss;
  // Bookkeeping.
  int log_every = 10;
  int validate_every = 250;
  int validation_pairs = 40;
  int checkpoint_every = 100;
  uint64_t seed = 0;
  std::string device = "cpu";

  void Check() const;
};

nlohmann::json ToJson(const TrainConfig& c);
// Reads a recipe; unknown keys are errors, missing keys keep their defaults. Relative
// `photos`, `init` and `init_coarse` paths are resolved against `base_dir` (the recipe's folder).
// Paths in a recipe may name environment variables as ${NAME}: ${ETO_DATA} (the data root)
// and ${ETO_RUNS} (training runs, generated rooms), so that no recipe hard-codes where data
// lives. An unset variable is an InvalidInput naming it; a relative value is relative to the
// working folder. Other relative paths are relative to `base_dir`, the recipe's folder.
std::string ExpandRecipeVariables(const std::string& path);
TrainConfig TrainConfigFromJson(const nlohmann::json& j, const std::string& base_dir = "");
TrainConfig LoadTrainConfig(const std::string& path);

// The learning rate at `step`: linear warm-up, then cosine decay to lr * min_lr_ratio.
double LearningRate(const TrainConfig& c, int step);
// Whether `step` trains on the depth pairs (see TrainConfig::depth_share).
bool IsDepthStep(const TrainConfig& c, int step);
// The indices depth step `step` passes to DepthPairs::Load on `rank` of `world` processes (see
// TrainConfig::depth_order): modulo list_size each is the list entry, and the quotient (the
// pass over the list) varies the entry's photometric draws from one pass to the next.
std::vector<int64_t> DepthBatchIndices(const TrainConfig& c, int step, int rank, int world,
                                       size_t list_size);

struct TrainSummary {
  int steps_done = 0;
  double seconds = 0;
  double last_loss = 0;
  nlohmann::json last_validation;
};

// Trains into `out_dir` (created if needed): out_dir/log.jsonl, out_dir/checkpoint/{model.etow,
// optimizer.pt, state.json}, out_dir/best.etow (best validation so far) and
// out_dir/config.json. With `resume`, continues from out_dir/checkpoint exactly where it
// stopped (same batches, same optimizer state; a checkpoint without optimizer.pt resumes with
// fresh AdamW moments). `stop_after` > 0 ends after that many steps of
// this call (for tests and time-boxed sessions), checkpointing first.
//
// With `distributed` enabled, each process trains on its own share of every global batch
// (batch_size pairs each; pair indices step * world * batch + rank * batch + k), gradients are
// averaged, and every process writes its own `out_dir` (give each rank its own folder).
TrainSummary Train(const TrainConfig& config, const std::string& out_dir, bool resume,
                   bool show_progress = true, int stop_after = 0,
                   const DistributedOptions& distributed = {});

#ifdef ETO_WITH_OPENCV  // RANSAC and patch alignment: OpenCV
// Validation metrics of a network on synthetic pairs from held-apart photos (see Train):
// corner accuracy of a RANSAC homography at 1/3/5 px, 1-px point accuracy, matches, and
// `batch_metrics` (the training log's per-batch metrics, averaged, on these pairs).
// In the coarse stage the network is validated coarse-only (each unit mapped by its own
// cell's hypothesis, no refinement): the untrained fine parts would only add noise.
// `foreground`: the share of pairs with a foreground layer (data::ForegroundOptions, the
// recipe's sizes and motions); 0, as training runs validate, gives single-homography pairs.
// Corner errors are the background's; point accuracy uses each layer's homography.
// `alignment`: patch alignment after the network with these options (as the matcher does by
// default); null: the network's own targets (the matcher's --no-align), which is what
// training runs validate, so that their logs stay comparable across sessions.
// `seed`: the pairs' draw (kValidationSeed, what every training run and `eto validate`
// use by default: the same photos and homography draws for every recipe, cropped to its
// size); another seed gives other pairs from the same held-apart photos (tuning sets apart
// from a decision set drawn with the default).
inline constexpr uint64_t kValidationSeed = 0x5EED;
nlohmann::json Validate(model::EtoNetwork& network, const data::PhotoCollection& photos,
                        const TrainConfig& config, double foreground = 0,
                        const PatchAlignmentOptions* alignment = nullptr,
                        uint64_t seed = kValidationSeed);
#endif

// Writes the inference weights of a checkpoint (a checkpoint folder, or a training output
// folder holding one) to `out`, with training metadata.
void ExportCheckpoint(const std::string& checkpoint, const std::string& out);

}  // namespace eto::train
