// The whole ETO network (paper Fig. 2) and its ablation variants, selected by EtoConfig.
#pragma once

#include <torch/torch.h>

#include <array>
#include <map>
#include <string>

#include "eto/model/backbone.h"
#include "eto/model/config.h"
#include "eto/model/decoder.h"
#include "eto/model/hypothesis_head.h"
#include "eto/model/inference_settings.h"
#include "eto/model/refinement.h"
#include "eto/model/segmentation.h"
#include "eto/model/transformer.h"

namespace eto::model {

// Per-stage wall time in ms, keyed by stage name: backbone, transformer, hypotheses,
// decoder, segmentation, refinement.
using StageTimes = std::map<std::string, double>;
class StageClock;

struct NetworkOutput {
  // base32 only.
  Hypotheses hypotheses;
  Segmented segmented;
  // base8 only: dual-softmax confidence matrix [B, N0, N1].
  torch::Tensor base8_conf;
  // Refinement output (undefined tensors without refinement). In inference on a single pair
  // (eval mode, B = 1) only the coarse matches that pass the coarse checks are refined, and
  // `refined` holds just those.
  Refined refined;
  // The middle refinement's output (mid_window > 0), for the same matches as `refined`:
  // its P_t is where the M3 refinement's window was centred.
  Refined mid_refined;

  // One candidate match per source unit (1/8 cell): [B, N, 2] pixels, [B, N] scores.
  torch::Tensor P_s;          // source positions in image 0: the unit anchors (grid.h)
  torch::Tensor P_t_coarse;   // target positions before refinement
  torch::Tensor P_t;          // final target positions
  torch::Tensor coarse_conf;  // hypothesis / dual-softmax confidence
  torch::Tensor fine_conf;    // fine confidence (1 without refinement)
  torch::Tensor keep;         // [B, N] bool: inside both images and above the thresholds
};

class EtoNetworkImpl : public torch::nn::Module {
 public:
  explicit EtoNetworkImpl(const EtoConfig& config);

  // image0 [B, C, H0, W0], image1 [B, C, H1, W1] normalised (ImagesToTensor), sides
  // multiples of 32; valid0 / valid1 = (height, width) of the real content (the rest is
  // padding). Stage times are recorded into `times` when given.
  NetworkOutput forward(const torch::Tensor& image0, const torch::Tensor& image1,
                        std::array<int64_t, 2> valid0, std::array<int64_t, 2> valid1,
                        StageTimes* times = nullptr);
  // The same in two steps, so that one image's backbone features serve many pairs:
  // forward_features(features_pair(image0, image1), ...) equals forward(image0, image1, ...).
  // features() of each image alone gives the same features up to float rounding (oneDNN's
  // batched convolutions round differently). Both run in bf16 when SetBf16 is on and return
  // f32 either way.
  BackboneFeatures features(const torch::Tensor& images);
  // Both images' features, as one batch when their sizes agree (faster on the CPU: each
  // thread takes an image instead of both splitting every layer).
  std::array<BackboneFeatures, 2> features_pair(const torch::Tensor& image0,
                                                const torch::Tensor& image1);
  // The same for the two images already stacked ([2B, C, H, W]: image 0's B, then image 1's).
  std::array<BackboneFeatures, 2> features_stacked(const torch::Tensor& images);
  // Adds to `f` (features() of an image that several pairs will use: batch matching) the
  // decoder's terms of that image alone (DecoderImageTerms), where the decoder can use them;
  // forward_features then spends about 40 % less of the decoder's arithmetic on each pair, for
  // the same outputs up to float rounding. Leaves f as it is elsewhere.
  void AddDecoderTerms(BackboneFeatures& f);
  NetworkOutput forward_features(const BackboneFeatures& f0, const BackboneFeatures& f1,
                                 std::array<int64_t, 2> valid0, std::array<int64_t, 2> valid1,
                                 StageTimes* times = nullptr);

  const EtoConfig& config() const { return config_; }
  // Runs the backbone in bf16 (CPU autocast); everything after it stays in f32.
  void SetBf16(bool on) { bf16_ = on; }
  bool Bf16() const { return bf16_; }
  // Inference: refine every candidate inside the image, whatever its coarse score (the worst
  // case, used by `eto bench` so that every variant does the same work with random weights).
  void SetRefineAll(bool on) { refine_all_ = on; }
  // Training the coarse stage: skip the decoder, the segmentation scores and the refinement
  // (their outputs would receive no gradient). base32 only.
  void SetCoarseOnly(bool on) { coarse_only_ = on; }
  bool is_coarse_only() const { return coarse_only_; }
  // Overrides the inference settings that are set (the others keep the file's); throws
  // InvalidInput (and changes nothing) for a value the network cannot use.
  void Apply(const InferenceSettings& settings);
  // Switches the segmentation's scoring (EtoConfig::seg_verify); the weights are the same.
  void SetSegVerify(bool verify);
  // Switches the refinements' soft-argmax (EtoConfig::peak_radius); same weights. Throws
  // InvalidInput (and changes nothing) for a radius a window cannot hold.
  void SetPeakRadius(int radius);

 private:
  // Everything after the backbone.
  NetworkOutput Match(const BackboneFeatures& f0, const BackboneFeatures& f1,
                      std::array<int64_t, 2> valid0, std::array<int64_t, 2> valid1,
                      StageClock& clock);

  EtoConfig config_;
  bool bf16_ = false;
  bool refine_all_ = false;
  bool coarse_only_ = false;
  Backbone backbone_{nullptr};
  torch::nn::Conv2d project_{nullptr};  // backbone 1/32 (or 1/8) -> d_model
  CoarseTransformer transformer_{nullptr};
  HypothesisHead head_{nullptr};
  Decoder decoder_{nullptr};
  Segmentation segmentation_{nullptr};
  UniRefinement mid_{nullptr};  // middle refinement on M2 (mid_window > 0)
  UniRefinement uni_{nullptr};
  BasicRefinement basic_{nullptr};
};
TORCH_MODULE(EtoNetwork);

// Number of parameters of a module.
int64_t CountParameters(const torch::nn::Module& module);

}  // namespace eto::model
