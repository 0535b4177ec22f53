// Image conventions, conversions and resize policies.
//
// Pixel convention (the one source of truth for all of eto): x to the right, y down, and
// integer coordinates at pixel CENTRES, so the top-left pixel covers [-0.5, 0.5]^2 and an
// image of width W spans x in [-0.5, W - 0.5]. Keypoints, homographies and intrinsics are all
// expressed in this convention. OpenCV's resize uses the same one.
#pragma once

#include <opencv2/core.hpp>

#include <string>

namespace eto {

// Converts any OpenCV image (8/16-bit integer or float; 1, 3 or 4 channels; BGR order as
// OpenCV loads it) to 8-bit with 1 or 3 channels. 16-bit is scaled by 255/65535, float images
// by 255 when their values lie in [0, 1] and by 255/max otherwise; an alpha channel is
// composited onto black (transparent regions become flat and yield no matches).
cv::Mat ToUint8(const cv::Mat& image);

// 8-bit grayscale of any image ToUint8 accepts.
cv::Mat ToGray(const cv::Mat& image);

// An axis-aligned scaling between an original image and a resized copy, in the pixel-centre
// convention above: x_resized = sx * (x_original + 0.5) - 0.5 (and likewise for y).
struct ImageTransform {
  double sx = 1.0;
  double sy = 1.0;

  cv::Point2d ToResized(const cv::Point2d& p) const;
  cv::Point2d ToOriginal(const cv::Point2d& p) const;
  // 3x3 matrix taking homogeneous original coordinates to resized ones.
  cv::Matx33d Matrix() const;
  bool IsIdentity() const { return sx == 1.0 && sy == 1.0; }
};

// How an image is resized before matching.
struct ResizeOptions {
  enum class Mode {
    kNone,        // keep the original size
    kLongerSide,  // scale (keeping the aspect ratio) so the longer side equals longer_side
    kMaxSide,     // like kLongerSide, but only ever shrink
    kFixed,       // resize to exactly width x height (the aspect ratio may change)
  };
  Mode mode = Mode::kNone;
  // Target of kLongerSide / kMaxSide, in pixels.
  int longer_side = 640;
  // Target of kFixed, in pixels.
  int width = 640;
  int height = 480;
  // After resizing, pad right and bottom with zeros up to a multiple of this (1: no padding).
  // Padding does not move any pixel, so it does not change the transform.
  int pad_multiple = 1;

  // Throws InvalidInput when a value is out of range.
  void Check() const;

  // Parses "none", "640" (longer side), "max:1600" (shrink only) or "640x480" (fixed).
  static ResizeOptions Parse(const std::string& text);
  std::string ToString() const;
};

struct ResizedImage {
  cv::Mat image;             // resized (and padded) pixels
  cv::Size valid_size;       // size of the resized content, before padding
  ImageTransform transform;  // original -> resized coordinates

  // The resized content without the padding (a view of `image`, no copy).
  cv::Mat Valid() const { return image(cv::Rect({0, 0}, valid_size)); }
};

// The size an image of `size` gets under `options` (before padding).
cv::Size ResizedSize(const cv::Size& size, const ResizeOptions& options);

// Resizes (area interpolation when shrinking, linear when enlarging) and pads.
ResizedImage ResizeImage(const cv::Mat& image, const ResizeOptions& options);

}  // namespace eto
