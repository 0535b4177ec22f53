// Feature extraction (paper Sec. 3.1): a ResNet-18-style CNN with taps at 1/2 ... 1/32.
#pragma once

#include <torch/torch.h>

#include "eto/model/config.h"
#include "eto/model/layers.h"

namespace eto::model {

// The decoder's terms of one image alone (DecoderImpl::ImageTerms): each decoder stage
// convolves cat(Up2(x), tap), which is conv(Up2(x)) + conv(tap) + bias, and the second part
// depends on the image alone. Computed once, they serve every pair the image is in.
struct DecoderImageTerms {
  torch::Tensor t16, t8, t4;  // the up16, up8, up4 stages' tap terms, bias included
  torch::Tensor t2;           // up2's at every 1/2 cell, bias included (the image as image 1)
  torch::Tensor t2_anchors;   // up2's at the unit anchors, without the bias (as image 0)
  bool defined() const { return t16.defined(); }
};

struct BackboneFeatures {
  torch::Tensor f2;   // [B, widths[0], H/2, W/2], taken before the stem's ReLU
  torch::Tensor f4;   // [B, widths[1], H/4, W/4]
  torch::Tensor f8;   // [B, widths[2], H/8, W/8]
  torch::Tensor f16;  // [B, widths[3], H/16, W/16]
  torch::Tensor f32;  // [B, widths[4], H/32, W/32]
  // Undefined unless EtoNetworkImpl::AddDecoderTerms computed them.
  DecoderImageTerms decoder;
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
