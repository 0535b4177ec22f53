#include "eto/model/image_tensor.h"

#include "eto/util/check.h"
#ifdef ETO_WITH_OPENCV
#include <opencv2/imgproc.hpp>

#include "eto/image/image.h"
#endif

namespace eto::model {

#ifdef ETO_WITH_OPENCV
torch::Tensor ImageToChannels(const cv::Mat& image, int in_channels) {
  ETO_CHECK(in_channels == 1 || in_channels == 3, "in_channels {}", in_channels);
  cv::Mat u8 = ToUint8(image);
  cv::Mat converted;
  if (in_channels == 3) {
    cv::cvtColor(u8, converted, u8.channels() == 1 ? cv::COLOR_GRAY2RGB : cv::COLOR_BGR2RGB);
  } else {
    converted = u8.channels() == 1 ? u8 : ToGray(u8);
  }
  if (!converted.isContinuous()) converted = converted.clone();
  return torch::from_blob(converted.data, {converted.rows, converted.cols, in_channels},
                          torch::kUInt8)
      .permute({2, 0, 1})
      .clone();
}

torch::Tensor ImageToTensor(const cv::Mat& image, int in_channels, const torch::Device& device) {
  return NormaliseImages(
      ImageToChannels(image, in_channels).to(device, torch::kFloat).div_(255.0).unsqueeze(0));
}
#endif

torch::Tensor NormaliseImages(const torch::Tensor& images) {
  if (images.size(1) == 3) {
    const auto mean = torch::tensor({0.485f, 0.456f, 0.406f}, images.options()).view({1, 3, 1, 1});
    const auto std = torch::tensor({0.229f, 0.224f, 0.225f}, images.options()).view({1, 3, 1, 1});
    return (images - mean) / std;
  }
  return (images - 0.45f) / 0.225f;
}

}  // namespace eto::model
