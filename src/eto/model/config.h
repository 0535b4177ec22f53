// Every width, depth and threshold of the ETO network, and the paper's ablation variants.
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <string>
#include <vector>

namespace eto::model {

// Coarse matching stage (paper Table 5 rows).
enum class CoarseKind {
  kBase32,  // 1/32 tokens, full softmax attention, homography hypotheses (ETO)
  kBase8,   // 1/8 tokens, linear attention, dual-softmax + mutual nearest neighbour (LoFTR)
};

// Refinement stage.
enum class RefinementKind {
  kNone,   // coarse matches only
  kBasic,  // LoFTR fine: self + cross attention on 5x5 windows of both images
  kUni,    // ETO: one uni-directional cross-attention from a single query to a 7x7 window
};

struct EtoConfig {
  // --- variant -----------------------------------------------------------------------
  CoarseKind coarse = CoarseKind::kBase32;
  // base32 only: each hypothesis is a homography; false keeps only its translation
  // (the "base32 w/o H" row).
  bool homography = true;
  // base32 only: choose each 1/8 unit's hypothesis among the 3x3 neighbouring cells'
  // (paper Sec. 3.4); false always takes the unit's own cell ("w/o segmentation").
  bool segmentation = true;
  RefinementKind refinement = RefinementKind::kUni;

  // --- backbone: ResNet-18 layout --------------------------------------------------------
  int in_channels = 3;  // 3: RGB with ImageNet normalisation; 1: grayscale
  // Widths of the stem (1/2) and of layer1..layer4 (1/4, 1/8, 1/16, 1/32).
  std::vector<int> widths = {64, 64, 128, 256, 512};
  // Residual blocks in layer1..layer4.
  std::vector<int> blocks = {2, 2, 2, 2};

  // --- coarse transformer ----------------------------------------------------------------
  int d_model = 256;
  int heads = 4;
  int layers = 5;  // pairs of (self, cross) layers
  // base8: dual-softmax temperature and coarse match threshold (LoFTR).
  float dual_softmax_temperature = 0.1f;
  float base8_threshold = 0.2f;

  // --- decoder ---------------------------------------------------------------------------
  int m2_dim = 128;  // M2 (1/8)
  int m3_dim = 64;   // M3 (1/2)

  // --- hypothesis head -------------------------------------------------------------------
  int corr_groups = 32;  // group-wise correlation groups (of d_model / groups channels)
  int corr_window = 5;   // target neighbourhood (cells) around the best cell
  int head_hidden = 256;

  // --- segmentation ----------------------------------------------------------------------
  int seg_dim = 128;
  // How the candidates are scored. false (the paper): from image 0 alone, the unit's M2
  // feature against each candidate cell's M1 feature (seg_dim projections, learned).
  // true (ours): against image 1, the cosine similarity of the unit's M2 feature with image
  // 1's M2 feature at the point the candidate's hypothesis maps the unit to (times the same
  // learned scale): the hypothesis that lands on a look-alike wins. Same weights either way.
  bool seg_verify = false;

  // --- refinement ------------------------------------------------------------------------
  int fine_window = 7;   // uni: target window at 1/2 (cells)
  int basic_window = 5;  // basic: windows at 1/2 on both images
  int fine_heads = 4;
  // Middle refinement (ours, beyond the paper): before the M3 refinement, the same
  // uni-directional cross-attention on M2 (1/8) in a mid_window x mid_window window of 1/8
  // cells (7: +-24 px) moves each coarse target, so that the true one falls inside the M3
  // window more often. 0 = off (the paper). Needs the uni-directional refinement.
  int mid_window = 0;
  // Where the refinements put the target in their window's heat map (an inference setting
  // like the thresholds; the weights do not depend on it). 0 (the paper, and how every
  // shipped network was trained): the soft-argmax over the whole window. r > 0 (ours): the
  // soft-argmax over the (2r + 1) x (2r + 1) cells around the heat map's peak, so that a
  // second mode elsewhere in the window no longer pulls the target between the two. Applies
  // to the M3 refinement (uni or basic) and the middle refinement alike (validation:
  // docs/TRAINING.md).
  int peak_radius = 0;

  // --- inference thresholds --------------------------------------------------------------
  float coarse_threshold = 0.4f;  // keep matches whose hypothesis confidence exceeds this
  float fine_threshold = 0.01f;   // ... and whose fine confidence exceeds this

  // Throws InvalidInput naming the first inconsistent field.
  void Check() const;

  // Named presets: "paper" (the paper's sizes), "small" (CPU-sized), "tiny" (tests).
  static EtoConfig Preset(const std::string& name);
  static std::vector<std::string> PresetNames();
  // Variant names (as `eto bench --variants`): "full", "uni-noseg", "basic", "base32-h",
  // "base32-noh", "base8", "base8-basic" (the paper's ablation rows) and "full-m2" (full with
  // the middle refinement, mid_window 7). Applied on top of a preset's sizes.
  void ApplyVariant(const std::string& name);
  static std::vector<std::string> VariantNames();
  // The variant name this config corresponds to ("" if none).
  std::string VariantName() const;
};

nlohmann::json ToJson(const EtoConfig& config);
// Reads a config written by ToJson; unknown or missing keys are errors (InvalidInput).
EtoConfig ConfigFromJson(const nlohmann::json& j);

}  // namespace eto::model
