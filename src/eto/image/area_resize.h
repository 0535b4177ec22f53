// Shrinking an 8-bit image by area averaging, equal byte for byte to OpenCV's INTER_AREA.
#pragma once

#include <opencv2/core.hpp>

namespace eto {

// cv::resize(image, out, size, 0, 0, cv::INTER_AREA) where neither axis grows and the factors
// are not both whole numbers (OpenCV's general area path, which recomputes each source row's
// horizontal sums for every output row that reads it, one tap at a time): the same weights
// and the same float operations in the same order, so the same bytes, with each source row's
// sums computed once per thread, each output cell's channels as one SSE vector, and the rows
// blended eight cells at a time where the CPU has AVX2 (a 1296x968 colour image to 640x478:
// 2.7 -> 1.2 ms on two threads). Returns false, leaving `out` alone, where that
// is not the case (not 8-bit, not 1, 3 or 4 channels, an axis grows, both factors whole): call
// cv::resize there (ResizeByArea does).
bool ShrinkByArea(const cv::Mat& image, cv::Size size, cv::Mat& out);

// cv::resize(image, out, size, 0, 0, cv::INTER_AREA), through ShrinkByArea where it applies.
void ResizeByArea(const cv::Mat& image, cv::Size size, cv::Mat& out);

}  // namespace eto
