#include "eto/testing/synthetic.h"

#include <unistd.h>

#include <opencv2/imgproc.hpp>

#include <cstdlib>
#include <filesystem>
#include <random>
#include <vector>

namespace eto::testing {

cv::Mat MakeTexturedImage(const cv::Size& size, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat acc(size, CV_32FC3, cv::Scalar::all(0));
  // Noise octaves from coarse to fine.
  for (int cell = 64; cell >= 4; cell /= 2) {
    cv::Mat small(std::max(2, size.height / cell), std::max(2, size.width / cell), CV_32FC3);
    rng.fill(small, cv::RNG::UNIFORM, cv::Scalar::all(-1), cv::Scalar::all(1));
    cv::Mat up;
    cv::resize(small, up, size, 0, 0, cv::INTER_CUBIC);
    acc += up * (cell / 64.0 * 40.0 + 10.0);
  }
  acc += cv::Scalar::all(128);
  cv::Mat image;
  acc.convertTo(image, CV_8UC3);
  // Shapes with sharp edges and corners.
  const int n = size.area() / 1500;
  for (int i = 0; i < n; ++i) {
    const cv::Scalar colour(rng.uniform(0, 256), rng.uniform(0, 256), rng.uniform(0, 256));
    const cv::Point c(rng.uniform(0, size.width), rng.uniform(0, size.height));
    const int r = rng.uniform(3, std::max(4, std::min(size.width, size.height) / 12));
    switch (rng.uniform(0, 3)) {
      case 0:
        cv::circle(image, c, r, colour, cv::FILLED, cv::LINE_AA);
        break;
      case 1:
        cv::rectangle(image, c, c + cv::Point(r, rng.uniform(3, r + 4)), colour, cv::FILLED);
        break;
      default: {
        std::vector<cv::Point> tri = {c, c + cv::Point(r, rng.uniform(-r, r)),
                                      c + cv::Point(rng.uniform(-r, r), r)};
        cv::fillConvexPoly(image, tri, colour, cv::LINE_AA);
      }
    }
  }
  cv::GaussianBlur(image, image, cv::Size(3, 3), 0.7);
  return image;
}

cv::Mat WarpImage(const cv::Mat& image, const cv::Matx33d& H, const cv::Size& size) {
  cv::Mat out;
  cv::warpPerspective(image, out, cv::Mat(H), size, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                      cv::Scalar::all(0));
  return out;
}

std::string ScratchDir() {
  static const std::filesystem::path root = [] {
    std::string tmpl = (std::filesystem::temp_directory_path() / "eto_test_XXXXXX").string();
    const char* made = ::mkdtemp(tmpl.data());
    std::filesystem::path p = made ? made : tmpl;
    static const std::string keep = p.string();
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(keep, ec);
    });
    return p;
  }();
  static int counter = 0;
  const auto dir = root / std::to_string(counter++);
  std::filesystem::create_directories(dir);
  return dir.string();
}

}  // namespace eto::testing
