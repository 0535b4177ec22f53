// The Matcher interface and its factory.
//
// Concrete matchers are created by name with CreateMatcher (eto/matchers/factory.h).
#pragma once

#include <opencv2/core.hpp>

#include <string>

#include "eto/core/matches.h"
#include "eto/image/image.h"

namespace eto {

// Options shared by all matchers; each method reads the fields that concern it.
struct MatcherOptions {
  // Method name (see MatcherNames() in eto/matchers/factory.h).
  std::string method = "sift";
  // Resize applied to both images before matching; matches come back in original pixels.
  // Default: only shrink images whose longer side exceeds 1600 px (huge photos stay bounded).
  ResizeOptions resize = ResizeOptions::Parse("max:1600");
  // Classical detectors: maximum number of features per image.
  int max_features = 4096;
  // SIFT / AKAZE: Lowe's ratio test threshold (nearest / second nearest distance).
  float ratio = 0.8f;
  // ORB: ratio test threshold (Hamming distances are coarse, so it is looser).
  float orb_ratio = 0.9f;
  // Keep only mutual nearest neighbours.
  bool cross_check = true;

  // eto: weights file (see eto/model/weights.h).
  std::string model_path;
  // eto: "cpu", "cuda" or "cuda:N".
  std::string device = "cpu";
  // eto: "f32" or "bf16" (bf16 autocast on the CPU).
  std::string dtype = "f32";
  // eto: coarse and fine confidence thresholds; negative keeps the model's own.
  float coarse_threshold = -1.f;
  float fine_threshold = -1.f;

  // Throws InvalidInput naming the bad field.
  void Check() const;
};

class Matcher {
 public:
  virtual ~Matcher() = default;

  // Matches two images of any size and type ToUint8 accepts. Resizes them per the options,
  // calls MatchResized and maps the keypoints back to original pixel coordinates.
  // Throws InvalidInput for empty or unsupported images.
  Matches Match(const cv::Mat& image0, const cv::Mat& image1);

  virtual std::string Name() const = 0;

 protected:
  explicit Matcher(const MatcherOptions& options) : options_(options) {}
  // Matches two 8-bit (1 or 3 channel) images; keypoints in their own pixel coordinates.
  virtual Matches MatchResized(const cv::Mat& image0, const cv::Mat& image1) = 0;

  MatcherOptions options_;
};

}  // namespace eto
