// Generated images: deterministic textures for tests and benchmarks (no data files needed).
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>

namespace eto {

// A deterministic textured colour image (multi-octave noise plus random shapes) with
// plenty of corners and blobs for detectors to find.
cv::Mat MakeTexturedImage(const cv::Size& size, uint64_t seed);

// Warps `image` by H (x1 ~ H x0, pixel centres at integers) into an image of `size`.
cv::Mat WarpImage(const cv::Mat& image, const cv::Matx33d& H, const cv::Size& size);

}  // namespace eto
