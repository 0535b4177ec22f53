#include "eto/image/synthetic.h"

#include <opencv2/imgproc.hpp>

#include <random>
#include <vector>

namespace eto {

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

}  // namespace eto
