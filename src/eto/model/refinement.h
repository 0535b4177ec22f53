// Refinement at M3 (1/2): the paper's uni-directional cross-attention (Sec. 3.5) and, for
// the ablation, LoFTR's basic refinement (self + cross attention on windows of both images).
// The same uni-directional block also runs on M2 (1/8) as our middle refinement
// (EtoConfig::mid_window).
#pragma once

#include <torch/torch.h>

#include "eto/model/config.h"
#include "eto/model/grid.h"
#include "eto/model/layers.h"
#include "eto/model/transformer.h"

namespace eto::model {

struct Refined {
  torch::Tensor P_t;      // [B, N, 2] refined target positions (pixels)
  torch::Tensor conf;     // [B, N] fine confidence in (0, 1) (undefined: middle refinement)
  torch::Tensor centre;   // [B, N, 2] pixel centre of the target window
  torch::Tensor weights;  // [B, N, K] attention / heat map over the K window cells
  torch::Tensor offsets;  // [K, 2] pixel offsets of the window cells from the centre
  int stride = 0;         // pixels between neighbouring window cells
};

// The points a refinement window may sit on: origin + stride * (i, j), one per cell of a
// feature level of that stride. M3: the 1/2-cell centres; M2: the unit anchors (grid.h), so
// that a unit's anchor is compared with target anchors.
struct Lattice {
  int stride;
  double origin;
  static Lattice Fine() { return {kFineStride, CellCentre(0, kFineStride)}; }
  static Lattice Middle() { return {kMiddleStride, UnitAnchor(0)}; }
  // Index (i, j) of the nearest lattice point of pixel positions [.., 2] (long).
  torch::Tensor Cells(const torch::Tensor& xy) const;
  // Nearest lattice point of pixel positions [.., 2].
  torch::Tensor Snap(const torch::Tensor& xy) const;
  // Pixel offsets [window^2, 2] (x, y) of a window x window block of cells, row-major.
  torch::Tensor WindowOffsets(int window, const torch::TensorOptions& options) const;
};

// Nearest 1/2-cell centre of pixel positions [.., 2] (Lattice::Fine().Snap).
torch::Tensor SnapToFineCell(const torch::Tensor& xy);

// The refined offset from a window's centre: the soft-argmax sum_k w_k offset_k of the heat
// map weights [B, N, K] (each row sums to 1) over the window cells' offsets [K, 2], or, with
// peak_radius r > 0 (EtoConfig::peak_radius), over the cells within r cells (Chebyshev)
// of each row's peak only, their weights renormalised. stride: pixels between window cells.
torch::Tensor WindowSoftArgmax(const torch::Tensor& weights, const torch::Tensor& offsets,
                               int stride, int peak_radius);

// The peak radius a refinement module's WindowSoftArgmax uses: its inference setting
// `peak_radius` in eval mode; 0 (the whole window, the paper's loss) in training mode,
// whatever the setting.
inline int SoftArgmaxRadius(const torch::nn::Module& module, int peak_radius) {
  return module.is_training() ? 0 : peak_radius;
}

// The heat map a refinement should produce for a true target at `target_offset` [B, N, 2]
// (pixels from the window centre): its bilinear split over the (up to) four window cells
// around it, w_k = max(0, 1 - |dx_k| / stride) * max(0, 1 - |dy_k| / stride), [B, N, K].
// Inside the window the weights sum to 1 and their soft-argmax is exactly the target; the
// heat-map loss (train/losses.h) is the cross-entropy against it.
torch::Tensor WindowTargetDistribution(const torch::Tensor& target_offset,
                                       const torch::Tensor& offsets, int stride);

// One query per match: the source M3 feature at P_s attends to the target M3 features of a
// 7x7 window around P_t (snapped to a 1/2 cell); K and V share one projection; a learned
// positional encoding marks the window offsets. Output: the soft-argmax of the attention
// over the window (-> refined P_t) and a fine confidence. The middle refinement is the same
// block on M2 with the Middle lattice and no confidence.
class UniRefinementImpl : public torch::nn::Module, public Fusable {
 public:
  // The paper's M3 refinement of `config`.
  explicit UniRefinementImpl(const EtoConfig& config);
  UniRefinementImpl(int dim, int window, int heads, Lattice lattice, bool confidence,
                    int peak_radius = 0);
  // query [B, N, dim]: source features at the matches' anchors; target [B, dim, h, w]: the
  // full target map of the lattice's level.
  Refined forward(const torch::Tensor& query, const torch::Tensor& target,
                  const torch::Tensor& P_t);
  // WindowSoftArgmax's peak radius at inference (EtoConfig::peak_radius; checked by the
  // config; SoftArgmaxRadius).
  void SetPeakRadius(int radius) { peak_radius_ = radius; }
  // The target map's projection (kv without its bias) as a oneDNN kernel for fp32 CPU
  // inference.
  void Fuse() override;
  void Unfuse() override;

 private:
  int window_, heads_, peak_radius_;
  Lattice lattice_;
  torch::nn::Linear q_{nullptr}, kv_{nullptr}, merge_{nullptr}, conf_{nullptr};
  std::shared_ptr<DnnlConv> map_dnnl_;  // after Fuse(): W_kv as a 1x1 conv, no bias
  torch::Tensor window_embed_;          // [K, m3_dim]
};
TORCH_MODULE(UniRefinement);

// LoFTR's fine stage: 5x5 windows around P_s (image 0) and P_t (image 1) at 1/2, one self +
// cross layer pair over the 2 x 25 tokens, then the centre source token's softmax heat map
// over the target window; the expectation of the offsets refines P_t.
class BasicRefinementImpl : public torch::nn::Module {
 public:
  explicit BasicRefinementImpl(const EtoConfig& config);
  Refined forward(const torch::Tensor& m3_0, const torch::Tensor& m3_1, const torch::Tensor& P_s,
                  const torch::Tensor& P_t);
  void SetPeakRadius(int radius) { peak_radius_ = radius; }  // as UniRefinementImpl's

 private:
  int window_, peak_radius_;
  AttentionLayer self_{nullptr}, cross_{nullptr};
  torch::nn::Linear conf_{nullptr};
};
TORCH_MODULE(BasicRefinement);

}  // namespace eto::model
