#include "eto/image/image.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "eto/image/area_resize.h"
#include "eto/util/check.h"

namespace eto {

namespace {

// Largest side of an image eto accepts at all; beyond it even a single decode risks memory.
// The largest side a resize may produce: 16384 px (a 16384 x 12288 RGB image is 600 MB; a
// larger target is a typo, not a request).
constexpr int kMaxDimension = 1 << 14;

cv::Mat DropAlpha(const cv::Mat& bgra) {
  // Composite onto black: colour * alpha.
  std::vector<cv::Mat> ch;
  cv::split(bgra, ch);
  cv::Mat alpha;
  ch[3].convertTo(alpha, CV_32F, 1.0 / 255.0);
  cv::Mat out;
  std::vector<cv::Mat> rgb(3);
  for (int i = 0; i < 3; ++i) {
    cv::Mat c;
    ch[i].convertTo(c, CV_32F);
    cv::multiply(c, alpha, c);
    c.convertTo(rgb[i], CV_8U);
  }
  cv::merge(rgb, out);
  return out;
}

}  // namespace

cv::Mat ToUint8(const cv::Mat& image) {
  ETO_REQUIRE(!image.empty(), "the image is empty (0 x 0 pixels)");
  const int channels = image.channels();
  ETO_REQUIRE(channels == 1 || channels == 3 || channels == 4,
              "images with {} channels are not supported (use 1, 3 or 4)", channels);
  cv::Mat u8;
  switch (image.depth()) {
    case CV_8U:
      u8 = image;
      break;
    case CV_8S:
      image.convertTo(u8, CV_8U, 1.0, 128.0);
      break;
    case CV_16U:
      image.convertTo(u8, CV_8U, 255.0 / 65535.0);
      break;
    case CV_16S:
      image.convertTo(u8, CV_8U, 255.0 / 65535.0, 128.0);
      break;
    default: {  // CV_32S, CV_32F, CV_64F (and 16F)
      cv::Mat f;
      image.convertTo(f, CV_32F);
      cv::patchNaNs(f, 0.0);
      double lo = 0, hi = 0;
      cv::minMaxLoc(f.reshape(1), &lo, &hi);
      const double scale = (lo >= 0.0 && hi <= 1.0) ? 255.0 : (hi > 0 ? 255.0 / hi : 1.0);
      f.convertTo(u8, CV_8U, scale);
      break;
    }
  }
  if (channels == 4) return DropAlpha(u8);
  return u8;
}

cv::Mat ToGray(const cv::Mat& image) {
  cv::Mat u8 = ToUint8(image);
  if (u8.channels() == 1) return u8;
  cv::Mat gray;
  cv::cvtColor(u8, gray, cv::COLOR_BGR2GRAY);
  return gray;
}

cv::Point2d ImageTransform::ToResized(const cv::Point2d& p) const {
  return {sx * (p.x + 0.5) - 0.5, sy * (p.y + 0.5) - 0.5};
}

cv::Point2d ImageTransform::ToOriginal(const cv::Point2d& p) const {
  return {(p.x + 0.5) / sx - 0.5, (p.y + 0.5) / sy - 0.5};
}

cv::Matx33d ImageTransform::Matrix() const {
  return {sx, 0.0, 0.5 * sx - 0.5, 0.0, sy, 0.5 * sy - 0.5, 0.0, 0.0, 1.0};
}

void ResizeOptions::Check() const {
  switch (mode) {
    case Mode::kNone:
      break;
    case Mode::kLongerSide:
    case Mode::kMaxSide:
      ETO_REQUIRE(longer_side >= 8 && longer_side <= kMaxDimension,
                  "resize: the longer side must be between 8 and {} pixels, got {}", kMaxDimension,
                  longer_side);
      break;
    case Mode::kFixed:
      ETO_REQUIRE(width >= 8 && height >= 8 && width <= kMaxDimension && height <= kMaxDimension,
                  "resize: width and height must be between 8 and {} pixels, got {}x{}",
                  kMaxDimension, width, height);
      break;
  }
  ETO_REQUIRE(pad_multiple >= 1 && pad_multiple <= 1024,
              "resize: pad multiple must be between 1 and 1024, got {}", pad_multiple);
}

ResizeOptions ResizeOptions::Parse(const std::string& text) {
  ResizeOptions o;
  const auto bad = [&]() {
    return InvalidInput(
        fmt::format("resize: cannot read '{}'; use 'none', a longer side such as '640', "
                    "'max:1600' (only shrink) or a fixed size such as '640x480'",
                    text));
  };
  if (text == "none") {
    o.mode = Mode::kNone;
    return o;
  }
  // A side: digits only, read without overflow (a huge number is reported as written).
  const auto side = [&](const std::string& digits) {
    if (digits.empty() || digits.size() > 9 ||
        digits.find_first_not_of("0123456789") != std::string::npos) {
      if (!digits.empty() && digits.find_first_not_of("0123456789") == std::string::npos)
        throw InvalidInput(
            fmt::format("resize: '{}' is larger than {} pixels", text, kMaxDimension));
      throw bad();
    }
    return std::stoi(digits);
  };
  const size_t x = text.find('x');
  if (text.rfind("max:", 0) == 0) {
    o.mode = Mode::kMaxSide;
    o.longer_side = side(text.substr(4));
  } else if (x != std::string::npos) {
    o.mode = Mode::kFixed;
    o.width = side(text.substr(0, x));
    o.height = side(text.substr(x + 1));
  } else {
    o.mode = Mode::kLongerSide;
    o.longer_side = side(text);
  }
  o.Check();
  return o;
}

std::string ResizeOptions::ToString() const {
  switch (mode) {
    case Mode::kNone:
      return "none";
    case Mode::kLongerSide:
      return std::to_string(longer_side);
    case Mode::kMaxSide:
      return "max:" + std::to_string(longer_side);
    case Mode::kFixed:
      return std::to_string(width) + "x" + std::to_string(height);
  }
  return "none";
}

cv::Size ResizedSize(const cv::Size& size, const ResizeOptions& options) {
  ETO_REQUIRE(size.width > 0 && size.height > 0, "cannot resize an empty image");
  const int longer = std::max(size.width, size.height);
  switch (options.mode) {
    case ResizeOptions::Mode::kNone:
      return size;
    case ResizeOptions::Mode::kMaxSide:
      if (longer <= options.longer_side) return size;
      [[fallthrough]];
    case ResizeOptions::Mode::kLongerSide: {
      const double s = static_cast<double>(options.longer_side) / longer;
      return {std::max(1, static_cast<int>(std::lround(size.width * s))),
              std::max(1, static_cast<int>(std::lround(size.height * s)))};
    }
    case ResizeOptions::Mode::kFixed:
      return {options.width, options.height};
  }
  return size;
}

ResizedImage ResizeImage(const cv::Mat& image, const ResizeOptions& options) {
  options.Check();
  ETO_REQUIRE(!image.empty(), "cannot resize an empty image");
  ResizedImage out;
  const cv::Size target = ResizedSize(image.size(), options);
  out.transform.sx = static_cast<double>(target.width) / image.cols;
  out.transform.sy = static_cast<double>(target.height) / image.rows;
  if (target == image.size()) {
    out.image = image;
  } else {
    if (target.area() < image.size().area())
      ResizeByArea(image, target, out.image);
    else
      cv::resize(image, out.image, target, 0, 0, cv::INTER_LINEAR);
  }
  out.valid_size = target;
  const int m = options.pad_multiple;
  const int pw = (m - target.width % m) % m;
  const int ph = (m - target.height % m) % m;
  if (pw > 0 || ph > 0) {
    cv::Mat padded;
    cv::copyMakeBorder(out.image, padded, 0, ph, 0, pw, cv::BORDER_CONSTANT, cv::Scalar::all(0));
    out.image = padded;
  }
  return out;
}

}  // namespace eto
