#include "eto/io/visualize.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>

#include "eto/image/image.h"

namespace eto {

namespace {

cv::Mat ToBgr(const cv::Mat& image) {
  cv::Mat u8 = ToUint8(image);
  if (u8.channels() == 3) return u8;
  cv::Mat bgr;
  cv::cvtColor(u8, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

}  // namespace

cv::Mat DrawMatches(const cv::Mat& image0, const cv::Mat& image1, const Matches& matches,
                    const MatchDrawOptions& options) {
  cv::Mat a = ToBgr(image0), b = ToBgr(image1);
  const int tallest = std::max(a.rows, b.rows);
  const double scale = options.max_height > 0
                           ? std::min(1.0, static_cast<double>(options.max_height) / tallest)
                           : 1.0;
  // Same scale for both images, so their relative sizes stay visible.
  ResizeOptions shrink;
  shrink.mode = ResizeOptions::Mode::kMaxSide;
  shrink.longer_side = std::max(8, static_cast<int>(std::max(a.cols, a.rows) * scale));
  const ResizedImage ra = ResizeImage(a, shrink);
  shrink.longer_side = std::max(8, static_cast<int>(std::max(b.cols, b.rows) * scale));
  const ResizedImage rb = ResizeImage(b, shrink);
  a = ra.image;
  b = rb.image;
  cv::Mat canvas(std::max(a.rows, b.rows), a.cols + b.cols, CV_8UC3, cv::Scalar::all(0));
  a.copyTo(canvas(cv::Rect(0, 0, a.cols, a.rows)));
  b.copyTo(canvas(cv::Rect(a.cols, 0, b.cols, b.rows)));

  cv::Mat levels(1, 256, CV_8U);
  for (int i = 0; i < 256; ++i) levels.at<uchar>(i) = static_cast<uchar>(i);
  cv::Mat colours;
  cv::applyColorMap(levels, colours, cv::COLORMAP_TURBO);

  const size_t n = matches.size();
  const size_t step = options.max_lines > 0 && n > static_cast<size_t>(options.max_lines)
                          ? n / options.max_lines
                          : 1;
  const cv::Point2d offset(a.cols, 0);
  constexpr int kShift = 4;  // sub-pixel line ends
  const auto fixed = [](const cv::Point2d& p) {
    return cv::Point(cvRound(p.x * (1 << kShift)), cvRound(p.y * (1 << kShift)));
  };
  for (size_t i = 0; i < n; i += step) {
    const float c = std::clamp(matches.confidence[i], 0.f, 1.f);
    const cv::Vec3b col = colours.at<cv::Vec3b>(0, static_cast<int>(c * 255));
    const cv::Point2d p0 = ra.transform.ToResized(matches.keypoints0[i]);
    const cv::Point2d p1 = rb.transform.ToResized(matches.keypoints1[i]) + offset;
    cv::line(canvas, fixed(p0), fixed(p1), cv::Scalar(col[0], col[1], col[2]), options.thickness,
             cv::LINE_AA, kShift);
  }
  return canvas;
}

}  // namespace eto
