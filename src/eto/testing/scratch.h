// Test helpers (tests never read ../shared).
#pragma once

#include <opencv2/core.hpp>

#include <optional>
#include <string>

#include "eto/image/synthetic.h"

namespace eto::testing {

using eto::MakeTexturedImage;
using eto::WarpImage;

// A new empty folder under the system temp dir, removed at process exit.
std::string ScratchDir();

// OpenCV's graf1 / graf3 (opencv-doc) with their true homography H13 (x3 ~ H x1); nothing
// when opencv-doc is not installed (scripts/setup.sh installs it).
struct KnownPair {
  cv::Mat image0, image1;
  cv::Matx33d H;
};
std::optional<KnownPair> OpenCvGrafPair();

}  // namespace eto::testing
