#include "eto/matching/view_search.h"

#include <fmt/format.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <sstream>

#include "eto/image/area_resize.h"
#include "eto/image/image.h"
#include "eto/util/check.h"
#include "eto/util/error.h"
#include "eto/util/parse.h"

namespace eto {

namespace {

int NormalisedRotation(int degrees) { return ((degrees % 360) + 360) % 360; }

// `image` narrowed to `narrow` of its extent along the direction `degrees` (counter-clockwise
// from x, as seen with y down): x' = A x + b with A = I - (1 - narrow) u u^T, b placing the
// narrowed image's extent at the canvas's top-left. Returns the 3x3 map.
cv::Matx33d NarrowAlong(const cv::Mat& image, double narrow, double degrees, cv::Mat& out) {
  const double a = degrees * CV_PI / 180.0, ux = std::cos(a), uy = -std::sin(a);
  const double k = 1.0 - narrow;
  const cv::Matx22d A(1 - k * ux * ux, -k * ux * uy, -k * ux * uy, 1 - k * uy * uy);
  double lo[2] = {1e300, 1e300}, hi[2] = {-1e300, -1e300};
  for (double x : {-0.5, image.cols - 0.5})
    for (double y : {-0.5, image.rows - 0.5}) {
      const cv::Vec2d q = A * cv::Vec2d(x, y);
      for (int i = 0; i < 2; ++i) lo[i] = std::min(lo[i], q[i]), hi[i] = std::max(hi[i], q[i]);
    }
  const cv::Size size(std::max(1, static_cast<int>(std::ceil(hi[0] - lo[0] - 1e-9))),
                      std::max(1, static_cast<int>(std::ceil(hi[1] - lo[1] - 1e-9))));
  const cv::Matx33d M(A(0, 0), A(0, 1), -0.5 - lo[0], A(1, 0), A(1, 1), -0.5 - lo[1], 0, 0, 1);
  // Anti-aliasing: a Gaussian along u (a tent across it, for lines between pixel centres).
  const double sigma = 0.8 * std::sqrt(1.0 / (narrow * narrow) - 1.0);
  const int r = std::max(1, static_cast<int>(std::ceil(3 * sigma)));
  cv::Mat kernel(2 * r + 1, 2 * r + 1, CV_32F);
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const double along = dx * ux + dy * uy, across = std::abs(dx * uy - dy * ux);
      kernel.at<float>(dy + r, dx + r) = static_cast<float>(
          std::exp(-along * along / (2 * sigma * sigma)) * std::max(0.0, 1.0 - across));
    }
  kernel /= cv::sum(kernel)[0];
  cv::Mat blurred;
  cv::filter2D(image, blurred, -1, kernel, cv::Point(-1, -1), 0, cv::BORDER_REFLECT);
  cv::warpAffine(blurred, out, cv::Mat(cv::Matx23d(M.val)), size, cv::INTER_LINEAR,
                 cv::BORDER_CONSTANT, cv::Scalar::all(0));
  return M;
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
  ETO_REQUIRE(!scales.empty() && !rotations.empty() && !tilts.empty() && !tilt_directions.empty(),
              "view search: give at least one scale, rotation, tilt and tilt direction (1, 0, "
              "1, 0: no search)");
  for (double t : tilts)
    ETO_REQUIRE(t >= 0.1 && t <= 10.0, "view search: tilts must lie in [0.1, 10], got {}", t);
  for (double d : tilt_directions)
    ETO_REQUIRE(d >= 0 && d < 180,
                "view search: tilt directions must lie in [0, 180) degrees, got {}", d);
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

std::vector<double> ViewSearchOptions::ParseTiltDirections(const std::string& text) {
  return ParseList<double>(text, "view tilt directions");
}

ImageView MakeView(const cv::Mat& image, double scale, int rotation, double narrow,
                   double narrow_deg) {
  ETO_REQUIRE(!image.empty(), "MakeView: the image is empty");
  ETO_REQUIRE(scale > 0 && scale <= 1, "MakeView: scale must lie in (0, 1], got {}", scale);
  ETO_REQUIRE(narrow > 0 && narrow <= 1, "MakeView: narrow must lie in (0, 1], got {}", narrow);
  ETO_REQUIRE(narrow_deg >= 0 && narrow_deg < 180,
              "MakeView: narrow_deg must lie in [0, 180), got {}", narrow_deg);
  ETO_REQUIRE(rotation % 90 == 0, "MakeView: rotation must be a multiple of 90, got {}", rotation);
  ImageView v;
  const bool along_axis = narrow == 1 || narrow_deg == 0 || narrow_deg == 90;
  const double narrow_x = narrow_deg == 0 ? narrow : 1.0;
  const double narrow_y = narrow_deg == 90 ? narrow : 1.0;
  if (scale < 1 || narrow_x < 1 || narrow_y < 1) {
    const cv::Size size(std::max(1, static_cast<int>(std::lround(image.cols * scale * narrow_x))),
                        std::max(1, static_cast<int>(std::lround(image.rows * scale * narrow_y))));
    ResizeByArea(image, size, v.image);
    v.from_image = ImageTransform{static_cast<double>(size.width) / image.cols,
                                  static_cast<double>(size.height) / image.rows}
                       .Matrix();
  } else {
    v.image = image;
  }
  if (!along_axis) {
    cv::Mat narrowed;  // never in place: v.image may share the caller's pixels
    v.from_image = NarrowAlong(v.image, narrow, narrow_deg, narrowed) * v.from_image;
    v.image = narrowed;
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
