// The result type shared by every matcher.
#pragma once

#include <opencv2/core.hpp>

#include <vector>

namespace eto {

// Correspondences between two images. keypoints0[i] in image 0 matches keypoints1[i] in
// image 1; both are in ORIGINAL pixel coordinates of the images passed to the matcher, with
// pixel centres at integer coordinates (see eto/image/image.h). confidence[i] is in [0, 1],
// higher is better; its meaning (ratio-test margin, network probability) is the matcher's.
struct Matches {
  std::vector<cv::Point2f> keypoints0;
  std::vector<cv::Point2f> keypoints1;
  std::vector<float> confidence;

  size_t size() const { return keypoints0.size(); }
  bool empty() const { return keypoints0.empty(); }
  void Reserve(size_t n) {
    keypoints0.reserve(n);
    keypoints1.reserve(n);
    confidence.reserve(n);
  }
  void Add(const cv::Point2f& p0, const cv::Point2f& p1, float conf) {
    keypoints0.push_back(p0);
    keypoints1.push_back(p1);
    confidence.push_back(conf);
  }
};

}  // namespace eto
