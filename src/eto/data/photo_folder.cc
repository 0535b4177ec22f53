// PhotoCollection from a folder of image files: the part of the photo source that needs
// OpenCV (decoding, area downscaling). Not compiled into the torch-only (GPU) build, which
// reads photo packs instead.
#include <opencv2/imgproc.hpp>

#include <filesystem>

#include "eto/data/homography_pairs.h"
#include "eto/io/image_io.h"
#include "eto/model/image_tensor.h"
#include "eto/util/check.h"

namespace eto::data {

void PhotoCollection::LoadFolder(const std::string& folder, int in_channels, int cache_side,
                                 int validation_every) {
  ETO_REQUIRE(validation_every >= 2, "validation_every must be >= 2");
  ETO_REQUIRE(cache_side >= 32, "cache_side must be >= 32");
  const std::vector<std::string> files = ListImages(folder, "photo folder");
  ETO_REQUIRE(files.size() >= 2, "photo folder '{}' holds {} images; at least 2 are needed", folder,
              files.size());
  for (size_t i = 0; i < files.size(); ++i) {
    cv::Mat image;
    try {
      image = LoadImage((std::filesystem::path(folder) / files[i]).string());
    } catch (const InvalidInput&) {
      continue;  // unreadable photos are skipped, not fatal
    }
    const int shorter = std::min(image.cols, image.rows);
    if (shorter > cache_side) {
      const double s = static_cast<double>(cache_side) / shorter;
      cv::resize(image, image, cv::Size(), s, s, cv::INTER_AREA);
    }
    const bool val = i % validation_every == 0;
    (val ? validation_ : train_).push_back(model::ImageToChannels(image, in_channels));
    (val ? validation_names_ : train_names_).push_back(files[i]);
  }
}

}  // namespace eto::data
