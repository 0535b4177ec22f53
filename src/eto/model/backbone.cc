#include "eto/model/backbone.h"

#include "eto/model/grid.h"
#include "eto/util/check.h"

namespace eto::model {

BasicBlockImpl::BasicBlockImpl(int in, int out, int stride) {
  conv1_ = register_module("conv1", ConvBn(in, out, 3, stride, true));
  conv2_ = register_module("conv2", ConvBn(out, out, 3, 1, false));
  if (stride != 1 || in != out)
    shortcut_ = register_module("shortcut", ConvBn(in, out, 1, stride, false));
}

torch::Tensor BasicBlockImpl::forward(const torch::Tensor& x) {
  return conv2_->AddRelu(conv1_(x), shortcut_ ? shortcut_(x) : x);
}

BackboneImpl::BackboneImpl(const EtoConfig& c) {
  // Stem: 7x7 stride 2 to 1/2 (ReLU applied after the f2 tap).
  stem_ = register_module("stem", ConvBn(c.in_channels, c.widths[0], 7, 2, false));
  int in = c.widths[0];
  for (int l = 0; l < 4; ++l) {
    torch::nn::Sequential seq;
    // layer1 follows a 3x3/2 max-pool (to 1/4); layers 2..4 halve with their first block.
    const int stride = l == 0 ? 1 : 2;
    for (int b = 0; b < c.blocks[l]; ++b) {
      seq->push_back(BasicBlock(in, c.widths[l + 1], b == 0 ? stride : 1));
      in = c.widths[l + 1];
    }
    layers_.push_back(register_module("layer" + std::to_string(l + 1), seq));
  }
}

BackboneFeatures BackboneImpl::forward(const torch::Tensor& images) {
  ETO_CHECK(images.dim() == 4 && images.size(2) % kSizeMultiple == 0 &&
                images.size(3) % kSizeMultiple == 0,
            "backbone input must be [B, C, H, W] with H, W multiples of {}", kSizeMultiple);
  BackboneFeatures f;
  // The convolutions run channels-last (oneDNN's fast layout on the CPU), and so do the taps.
  f.f2 = stem_(images.contiguous(torch::MemoryFormat::ChannelsLast));
  // The stem's ReLU after the pooling, on a quarter of the cells: the maximum of rectified
  // values is the rectified maximum.
  auto x = torch::max_pool2d(f.f2, 3, 2, 1);
  x.relu_();
  f.f4 = layers_[0]->forward(x);
  f.f8 = layers_[1]->forward(f.f4);
  f.f16 = layers_[2]->forward(f.f8);
  f.f32 = layers_[3]->forward(f.f16);
  return f;
}

}  // namespace eto::model
