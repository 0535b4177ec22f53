// Feature extraction (paper Sec. 3.1): a ResNet-18-style CNN with taps at 1/2 ... 1/32.
#pragma once

#include <torch/torch.h>

#include "eto/model/config.h"
#include "eto/model/layers.h"

namespace eto::model {

struct BackboneFeatures {
  torch::Tensor f2;   // [B, widths[0], H/2, W/2], taken before the stem's ReLU
  torch::Tensor f4;   // [B, widths[1], H/4, W/4]
  torch::Tensor f8;   // [B, widths[2], H/8, W/8]
  torch::Tensor f16;  // [B, widths[3], H/16, W/16]
  torch::Tensor f32;  // [B, widths[4], H/32, W/32]
};

// ResNet basic block: two 3x3 ConvBn with a (1x1 ConvBn) shortcut when the shape changes.
class BasicBlockImpl : public torch::nn::Module {
 public:
  BasicBlockImpl(int in, int out, int stride);
  torch::Tensor forward(const torch::Tensor& x);

 private:
  ConvBn conv1_{nullptr}, conv2_{nullptr}, shortcut_{nullptr};
};
TORCH_MODULE(BasicBlock);

class BackboneImpl : public torch::nn::Module {
 public:
  explicit BackboneImpl(const EtoConfig& config);
  // images [B, in_channels, H, W], normalised (see ImagesToTensor), H and W multiples of 32.
  BackboneFeatures forward(const torch::Tensor& images);

 private:
  ConvBn stem_{nullptr};
  std::vector<torch::nn::Sequential> layers_;
};
TORCH_MODULE(Backbone);

}  // namespace eto::model
