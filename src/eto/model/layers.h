// Building blocks shared by the ETO network's modules.
#pragma once

#include <torch/torch.h>

#include <initializer_list>
#include <memory>
#include <vector>

#include "eto/model/dnnl_kernels.h"

namespace eto::model {

// FLOP accounting for `eto bench`: modules add the multiply-adds (x2) of their convs,
// linears and attention products while a FlopCount is alive on the thread.
class FlopCount {
 public:
  FlopCount();
  ~FlopCount();
  double total() const { return total_; }
  static void Add(double flops);

 private:
  double total_ = 0.0;
  FlopCount* previous_;
};

// A module with an inference form: Fuse() folds what training keeps apart (batch norms) and
// prepares its kernels (DnnlConv); Unfuse() returns to the trainable form. The weights must
// not change while fused (FuseForInference after loading them).
class Fusable {
 public:
  virtual ~Fusable() = default;
  virtual void Fuse() = 0;
  virtual void Unfuse() = 0;
};

// Conv2d (no bias) + BatchNorm2d (+ ReLU). Fuse() folds the BatchNorm into the conv for
// inference (the BatchNorm then stays unused; its tensors remain for saving).
class ConvBnImpl : public torch::nn::Module, public Fusable {
 public:
  ConvBnImpl(int in, int out, int kernel, int stride, bool relu);
  torch::Tensor forward(const torch::Tensor& x);
  // The same layer evaluated with another stride and padding (e.g. only at every 4th pixel).
  torch::Tensor Apply(const torch::Tensor& x, int64_t stride, int64_t padding);
  // relu(layer(x) + residual) for a layer without a ReLU of its own (a residual block's last
  // conv).
  torch::Tensor AddRelu(const torch::Tensor& x, const torch::Tensor& residual);
  void Fuse() override;
  void Unfuse() override {
    fused_ = false;
    dnnl_.reset();
  }
  // After Fuse(): the layer is relu?(conv2d(x, fused_weight(), fused_bias(), stride, padding)).
  bool fused() const { return fused_; }
  const torch::Tensor& fused_weight() const { return fused_weight_; }
  const torch::Tensor& fused_bias() const { return fused_bias_; }
  bool relu() const { return relu_; }

 private:
  torch::nn::Conv2d conv_{nullptr};
  torch::nn::BatchNorm2d bn_{nullptr};
  bool relu_;
  int64_t stride_, padding_;
  // The FLOP count of one evaluation with output y (returns y).
  torch::Tensor Counted(const torch::Tensor& y) const;
  // Whether this evaluation runs through dnnl_ (inputs: the layer's input first).
  bool OnDnnl(std::initializer_list<torch::Tensor> inputs) const;

  bool fused_ = false;
  torch::Tensor fused_weight_, fused_bias_;
  // After Fuse(), where the build has oneDNN: fp32 CPU inference runs through it.
  std::shared_ptr<DnnlConv> dnnl_;
};
TORCH_MODULE(ConvBn);

// Fuses every Fusable module in `module` (recursively; every ConvBn first, so that the
// others may read the folded weights), or undoes it.
void FuseForInference(torch::nn::Module& module);
void UnfuseForInference(torch::nn::Module& module);

// x W^T + b over the last dimension of x [..., k] (W [m, k], b [m] or undefined). In fp32 CPU
// inference it runs as a 1x1 convolution of the rows laid out channels-last, which oneDNN
// computes 2-3x faster than the BLAS matrix product at the network's sizes (a few hundred to a
// few thousand rows of 32-256 channels); the same arithmetic up to float rounding.
torch::Tensor Linear(const torch::Tensor& x, const torch::Tensor& weight,
                     const torch::Tensor& bias = {});

// A linear layer (through Linear) that counts its FLOPs.
torch::Tensor CountedLinear(torch::nn::Linear& layer, const torch::Tensor& x);

// A linear layer with its inference kernel: once fused, fp32 CPU inference runs x W^T + b
// (and the ReLU after it) as one oneDNN 1x1 convolution of the rows (DnnlConv: compiled once
// per row count, the weights reordered once); otherwise CountedLinear. For rows whose count
// the image size fixes (the transformer's tokens), not per-match rows: each new count
// compiles a kernel. The owning module registers the layer and forwards Fuse / Unfuse.
class FusedLinear {
 public:
  FusedLinear() = default;
  explicit FusedLinear(torch::nn::Linear layer) : layer_(std::move(layer)) {}
  // relu(layer(x)) with `relu`, else layer(x); counts its FLOPs.
  torch::Tensor operator()(const torch::Tensor& x, bool relu = false);
  void Fuse();
  void Unfuse() { dnnl_.reset(); }

 private:
  torch::nn::Linear layer_{nullptr};
  std::shared_ptr<DnnlConv> dnnl_;
};

// Linear layers with ReLU in between (none after the last).
class MlpImpl : public torch::nn::Module, public Fusable {
 public:
  explicit MlpImpl(const std::vector<int>& sizes);
  torch::Tensor forward(torch::Tensor x);
  void Fuse() override;
  void Unfuse() override;

 private:
  std::vector<FusedLinear> layers_;
};
TORCH_MODULE(Mlp);

// Learned positional encoding: an MLP on normalised (x, y) cell coordinates in [0, 1].
class PositionEncodingImpl : public torch::nn::Module {
 public:
  explicit PositionEncodingImpl(int dim);
  // Encoding of every cell of an h x w grid, row-major: [h * w, dim].
  torch::Tensor forward(int64_t h, int64_t w, const torch::TensorOptions& options);

 private:
  Mlp mlp_{nullptr};
};
TORCH_MODULE(PositionEncoding);

// Multi-head scaled dot-product attention. q [B, H, Nq, D], k/v [B, H, Nk, D];
// key_valid [B, Nk] (bool, optional) hides invalid keys. -> [B, H, Nq, D].
torch::Tensor SoftmaxAttention(const torch::Tensor& q, const torch::Tensor& k,
                               const torch::Tensor& v, const torch::Tensor& key_valid = {});
// LoFTR's linear attention with the elu + 1 feature map; same shapes.
torch::Tensor LinearAttention(const torch::Tensor& q, const torch::Tensor& k,
                              const torch::Tensor& v, const torch::Tensor& key_valid = {});

// [B, N, H*D] <-> [B, H, N, D]
torch::Tensor SplitHeads(const torch::Tensor& x, int heads);
torch::Tensor MergeHeads(const torch::Tensor& x);

// Whether a hand-written CPU loop may stand in for a tensor expression: inference (no
// autograd, no CPU autocast) on fp32 CPU tensors (the fused window attention, segmentation's
// verified scores, the oneDNN convolutions).
bool FusedCpuPathApplies(std::initializer_list<torch::Tensor> inputs);

// Samples feature maps f [B, C, h, w] of a level with `stride` at pixel positions
// xy [B, N, 2] (pixel centres at integers, eto/image/image.h), bilinearly, zeros outside:
// -> [B, N, C].
torch::Tensor SampleAtPixels(const torch::Tensor& f, const torch::Tensor& xy, int stride);

}  // namespace eto::model
