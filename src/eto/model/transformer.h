// The coarse transformer (paper Sec. 3.2): interleaved self / cross attention layers on the
// coarse tokens of both images, each layer x += MLP(cat[x, attention(x, source)]),
// with a learned positional encoding added to queries and keys, and no normalisation.
#pragma once

#include <torch/torch.h>

#include <array>
#include <utility>

#include "eto/model/layers.h"

namespace eto::model {

class AttentionLayerImpl : public torch::nn::Module, public Fusable {
 public:
  AttentionLayerImpl(int dim, int heads, bool linear);
  // x [B, N, d] attends to source [B, M, d]; x_pe / source_pe [N, d] / [M, d] (or undefined)
  // are added to queries / keys; source_valid [B, M] hides padded tokens. -> [B, N, d]
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& source,
                        const torch::Tensor& x_pe, const torch::Tensor& source_pe,
                        const torch::Tensor& source_valid);
  void Fuse() override;
  void Unfuse() override;

 private:
  int heads_;
  bool linear_;
  FusedLinear q_, k_, v_, merge_;
  Mlp mlp_{nullptr};
};
TORCH_MODULE(AttentionLayer);

class CoarseTransformerImpl : public torch::nn::Module {
 public:
  // `pairs` (self, cross) layer pairs; linear: LoFTR's linear attention instead of softmax.
  CoarseTransformerImpl(int dim, int heads, int pairs, bool linear);
  // x0 [B, N0, d] on a h0 x w0 grid, x1 [B, N1, d] on h1 x w1; valid* [B, N*] (optional).
  std::pair<torch::Tensor, torch::Tensor> forward(torch::Tensor x0, torch::Tensor x1,
                                                  std::array<int64_t, 2> grid0,
                                                  std::array<int64_t, 2> grid1,
                                                  const torch::Tensor& valid0,
                                                  const torch::Tensor& valid1);

 private:
  PositionEncoding pe_{nullptr};
  std::vector<AttentionLayer> self_, cross_;
};
TORCH_MODULE(CoarseTransformer);

}  // namespace eto::model
