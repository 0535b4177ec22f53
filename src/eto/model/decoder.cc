#include "eto/model/decoder.h"

#include "eto/model/grid.h"
#include "eto/util/check.h"

namespace eto::model {

namespace {

torch::Tensor Up2(const torch::Tensor& x) {
  return torch::nn::functional::interpolate(x, torch::nn::functional::InterpolateFuncOptions()
                                                   .scale_factor(std::vector<double>{2.0, 2.0})
                                                   .mode(torch::kBilinear)
                                                   .align_corners(false));
}

torch::Tensor Conv1x1(torch::nn::Conv2d& conv, const torch::Tensor& x) {
  const auto y = conv(x);
  FlopCount::Add(2.0 * y.numel() * x.size(1));
  return y;
}

}  // namespace

DecoderImpl::DecoderImpl(const EtoConfig& c, int start_stride) : start_stride_(start_stride) {
  ETO_CHECK(start_stride == 32 || start_stride == 8, "start stride {}", start_stride);
  int in = c.d_model;
  if (start_stride == 32) {
    up16_ = register_module("up16", ConvBn(in + c.widths[3], c.d_model, 3, 1, true));
    in = c.d_model;
  }
  up8_ = register_module("up8", ConvBn(in + c.widths[2], c.m2_dim, 3, 1, true));
  out2_ =
      register_module("out2", torch::nn::Conv2d(torch::nn::Conv2dOptions(c.m2_dim, c.m2_dim, 1)));
  up4_ = register_module("up4", ConvBn(c.m2_dim + c.widths[1], c.m3_dim, 3, 1, true));
  up2_ = register_module("up2", ConvBn(c.m3_dim + c.widths[0], c.m3_dim, 3, 1, true));
  out3_ =
      register_module("out3", torch::nn::Conv2d(torch::nn::Conv2dOptions(c.m3_dim, c.m3_dim, 1)));
}

DecodedFeatures DecoderImpl::forward(const torch::Tensor& coarse, const BackboneFeatures& s,
                                     M3Mode mode) {
  torch::Tensor x = coarse;
  if (start_stride_ == 32) x = up16_(torch::cat({Up2(x), s.f16}, 1));
  // base32 arrives at 1/16 and is upsampled; base8 tokens are already at 1/8.
  x = up8_(torch::cat({start_stride_ == 32 ? Up2(x) : x, s.f8}, 1));
  DecodedFeatures d;
  d.m2 = Conv1x1(out2_, x);
  if (mode == M3Mode::kNone) return d;
  x = up4_(torch::cat({Up2(x), s.f4}, 1));
  x = torch::cat({Up2(x), s.f2}, 1);
  if (mode == M3Mode::kFull) {
    x = up2_(x);
  } else {
    // The 3x3 conv centred on 1/2 cell (4r + 2, 4c + 2) of every unit: drop the first row and
    // column, then a stride-4 conv without padding lands exactly on those cells.
    x = up2_->Apply(x.narrow(2, 1, x.size(2) - 1).narrow(3, 1, x.size(3) - 1), kFinePerUnit, 0);
  }
  d.m3 = Conv1x1(out3_, x);
  return d;
}

}  // namespace eto::model
