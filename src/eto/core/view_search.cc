#include "eto/core/view_search.h"

#include <fmt/format.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <sstream>

#include "eto/image/image.h"
#include "eto/util/check.h"
#include "eto/util/error.h"

namespace eto {

namespace {

int NormalisedRotation(int degrees) { return ((degrees % 360) + 360) % 360; }

template <typename T>
std::vector<T> ParseList(const std::string& text, const char* what) {
  std::vector<T> values;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::stringstream one(item);
    T v{};
    char rest = 0;
    ETO_REQUIRE(static_cast<bool>(one >> v) && !(one >> rest),
                "{}: '{}' is not a comma-separated list of numbers (e.g. {})", what, text,
                std::is_integral_v<T> ? "0,90,-90" : "1,0.5,2");
    values.push_back(v);
  }
  ETO_REQUIRE(!values.empty(), "{}: give at least one value", what);
  return values;
}

}  // namespace

StageUse ParseStageUse(const std::string& text, const char* stage) {
  if (text == "auto") return StageUse::kAuto;
  if (text == "on") return StageUse::kOn;
  if (text == "off") return StageUse::kOff;
  throw InvalidInput(fmt::format("{}: '{}' is not a choice; use auto, on or off", stage, text));
}

bool ViewSearchOptions::HasViews() const {
  return scales.size() > 1 || rotations.size() > 1 || tilts.size() > 1 ||
         (!scales.empty() && scales[0] != 1.0) ||
         (!rotations.empty() && NormalisedRotation(rotations[0]) != 0) ||
         (!tilts.empty() && tilts[0] != 1.0);
}

void ViewSearchOptions::Check() const {
  ETO_REQUIRE(!scales.empty() && !rotations.empty() && !tilts.empty(),
              "view search: give at least one scale, rotation and tilt (1, 0, 1: no search)");
  for (double t : tilts)
    ETO_REQUIRE(t >= 0.1 && t <= 10.0, "view search: tilts must lie in [0.1, 10], got {}", t);
  for (double s : scales)
    ETO_REQUIRE(s >= 0.1 && s <= 10.0, "view search: scales must lie in [0.1, 10], got {}", s);
  for (int r : rotations)
    ETO_REQUIRE(r % 90 == 0, "view search: rotations must be multiples of 90 degrees, got {}", r);
  ETO_REQUIRE(accept_inlier_ratio >= 0 && accept_inlier_ratio <= 1,
              "view search: accept_inlier_ratio must lie in [0, 1], got {}", accept_inlier_ratio);
  ETO_REQUIRE(min_inliers >= 8, "view search: min_inliers must be at least 8, got {}", min_inliers);
  ETO_REQUIRE(ransac_px > 0, "view search: ransac_px must be positive, got {}", ransac_px);
}

std::vector<double> ViewSearchOptions::ParseScales(const std::string& text) {
  return ParseList<double>(text, "view scales");
}

std::vector<int> ViewSearchOptions::ParseRotations(const std::string& text) {
  return ParseList<int>(text, "view rotations");
}

std::vector<double> ViewSearchOptions::ParseTilts(const std::string& text) {
  return ParseList<double>(text, "view tilts");
}

ImageView MakeView(const cv::Mat& image, double scale, int rotation, double narrow) {
  ETO_REQUIRE(!image.empty(), "MakeView: the image is empty");
  ETO_REQUIRE(scale > 0 && scale <= 1, "MakeView: scale must lie in (0, 1], got {}", scale);
  ETO_REQUIRE(narrow > 0 && narrow <= 1, "MakeView: narrow must lie in (0, 1], got {}", narrow);
  ETO_REQUIRE(rotation % 90 == 0, "MakeView: rotation must be a multiple of 90, got {}", rotation);
  ImageView v;
  if (scale < 1 || narrow < 1) {
    const cv::Size size(std::max(1, static_cast<int>(std::lround(image.cols * scale * narrow))),
                        std::max(1, static_cast<int>(std::lround(image.rows * scale))));
    cv::resize(image, v.image, size, 0, 0, cv::INTER_AREA);
    v.from_image = ImageTransform{static_cast<double>(size.width) / image.cols,
                                  static_cast<double>(size.height) / image.rows}
                       .Matrix();
  } else {
    v.image = image;
  }
  const double w = v.image.cols, h = v.image.rows;
  cv::Matx33d turn = cv::Matx33d::eye();
  cv::Mat turned;  // never in place: v.image may share the caller's pixels
  switch (NormalisedRotation(rotation)) {
    case 90:  // counter-clockwise: (x, y) -> (y, w - 1 - x)
      cv::rotate(v.image, turned, cv::ROTATE_90_COUNTERCLOCKWISE);
      turn = cv::Matx33d(0, 1, 0, -1, 0, w - 1, 0, 0, 1);
      break;
    case 180:
      cv::rotate(v.image, turned, cv::ROTATE_180);
      turn = cv::Matx33d(-1, 0, w - 1, 0, -1, h - 1, 0, 0, 1);
      break;
    case 270:  // clockwise: (x, y) -> (h - 1 - y, x)
      cv::rotate(v.image, turned, cv::ROTATE_90_CLOCKWISE);
      turn = cv::Matx33d(0, -1, h - 1, 1, 0, 0, 0, 0, 1);
      break;
    default:
      break;
  }
  if (!turned.empty()) v.image = turned;
  v.from_image = turn * v.from_image;
  return v;
}

int FundamentalInliers(const std::vector<cv::Point2f>& points0,
                       const std::vector<cv::Point2f>& points1, double threshold_px) {
  if (points0.size() < 8 || points0.size() != points1.size()) return 0;
  std::vector<uchar> mask;
  const cv::Mat F =
      cv::findFundamentalMat(points0, points1, cv::FM_RANSAC, threshold_px, 0.999, mask);
  if (F.empty()) return 0;
  return cv::countNonZero(mask);
}

}  // namespace eto
