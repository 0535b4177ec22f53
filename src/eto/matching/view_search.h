// View search (ours): match image 0 under several scales and quarter-turn rotations and keep
// the view whose matches a fundamental matrix explains best. A network trained on moderate
// scale changes and rotations then also matches pairs beyond them (a 2-3x zoom, a camera
// turned on its side), at the price of one matching pass per view tried; a pair the first
// view explains costs that one pass.
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace eto {

// Whether an optional matching stage (the view search, the rewarp) runs.
enum class StageUse {
  kAuto,  // for the learned matcher (eto), not for the classical baselines
  kOn,    // for every method
  kOff,
};
// Parses "auto", "on" or "off"; throws InvalidInput naming `stage`.
StageUse ParseStageUse(const std::string& text, const char* stage);

struct ViewSearchOptions {
  // On by default for eto: on held-apart validation pairs it solved most pairs beyond the
  // training ranges and cost nothing on the others (docs/EXPERIMENTS.md).
  StageUse use = StageUse::kAuto;
  // Scale ratios tried, in order: r < 1 shrinks image 0 by r (image 1 shows the scene
  // smaller, e.g. zoomed out), r > 1 shrinks image 1 by 1 / r. Relative to the sizes after
  // MatcherOptions::resize; nothing is ever enlarged. In [0.1, 10].
  std::vector<double> scales = {1.0, 0.5};
  // Rotations of image 0 tried, in degrees counter-clockwise: 0, 90, 180 or 270 (-90).
  std::vector<int> rotations = {0, 90, -90};
  // Tilts tried (ASIFT's simulated viewpoints, along the images' x axis): t > 1 narrows
  // image 0 to 1 / t of its width (image 1 sees the scene foreshortened: a camera moved
  // sideways round a facade), t < 1 narrows image 1 to t of its width. In [0.1, 10].
  std::vector<double> tilts = {1.0};
  // Directions the tilts narrow along, in degrees counter-clockwise from the x axis, in
  // [0, 180): 0 narrows the width, 90 the height, 45 and 135 the diagonals. ASIFT samples
  // them too: a plane seen from the side is foreshortened along whatever direction the camera
  // moved in. Every tilt other than 1 is tried along each of them (tilt 1 once).
  std::vector<double> tilt_directions = {0.0};
  // Views are tried rotation by rotation, each with every scale, starting from (first
  // rotation, first scale): first the untilted views, then each of those with every other
  // tilt (along every direction). Untilted views win most pairs, and a time budget
  // (MatcherOptions::time_budget_ms) spends its passes on them first. The search stops at the first
  // view whose matches have at least min_inliers fundamental-matrix inliers making up at least
  // accept_inlier_ratio of them. 0.3 rather than a half: real 3D pairs the first view already
  // matches well often keep only 30-50 % of their matches within 2 px of one F, and went on to try
  // every other view (same accuracy on the held-apart posed scenes and synthetic wide pairs, 40 %
  // less time; docs/EXPERIMENTS.md).
  double accept_inlier_ratio = 0.3;
  int min_inliers = 30;
  // RANSAC threshold of the fundamental matrix, in pixels of image 1 after the resize.
  double ransac_px = 2.0;

  // More than the one identity view.
  bool HasViews() const;
  // Throws InvalidInput naming the bad field.
  void Check() const;
  // Parses "1,0.5,2" / "0,90,-90" (the CLI's lists); throws InvalidInput.
  static std::vector<double> ParseScales(const std::string& text);
  static std::vector<int> ParseRotations(const std::string& text);
  static std::vector<double> ParseTilts(const std::string& text);
  static std::vector<double> ParseTiltDirections(const std::string& text);
};

// A view of an image: its pixels and the map from the image's pixels to the view's (the
// pixel-centre convention of eto/image/image.h).
struct ImageView {
  cv::Mat image;
  cv::Matx33d from_image = cv::Matx33d::eye();
};

// `image` shrunk by `scale` (<= 1, area interpolation), narrowed to `narrow` (<= 1) of its
// extent along the direction `narrow_deg` (degrees counter-clockwise from x: 0 narrows the
// width, 90 the height, both by the same area resize; other directions by an affine warp onto
// the canvas that holds the whole narrowed image, black around it, after a Gaussian blur
// along the direction of ASIFT's sigma 0.8 sqrt(1 / narrow^2 - 1) against aliasing), and then
// turned by `rotation` degrees counter-clockwise (a multiple of 90).
ImageView MakeView(const cv::Mat& image, double scale, int rotation, double narrow = 1.0,
                   double narrow_deg = 0.0);

// Fundamental-matrix RANSAC inliers of correspondences (0 with fewer than 8).
int FundamentalInliers(const std::vector<cv::Point2f>& points0,
                       const std::vector<cv::Point2f>& points1, double threshold_px);

}  // namespace eto
