// The Matcher interface and its factory.
//
// Concrete matchers are created by name with CreateMatcher (eto/matching/factory.h).
#pragma once

#include <opencv2/core.hpp>

#include <array>
#include <memory>
#include <string>

#include "eto/matching/matches.h"
#include "eto/matching/rewarp.h"
#include "eto/matching/time_budget.h"
#include "eto/matching/view_search.h"
#include "eto/matching/patch_alignment.h"
#include "eto/image/image.h"
#include "eto/model/inference_settings.h"
#include "eto/util/error.h"

namespace eto {

// Options shared by all matchers; each method reads the fields that concern it.
struct MatcherOptions {
  // Method name (see MatcherNames() in eto/matching/factory.h): the ETO network by default.
  std::string method = "eto";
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

  // eto: weights file (see eto/model/weights.h); empty: the shipped model (DefaultModelPath()
  // in eto/matching/factory.h).
  std::string model_path;
  // eto: "cpu", "cuda" or "cuda:N".
  std::string device = "cpu";
  // eto: "f32" or "bf16" (bf16 autocast on the CPU).
  std::string dtype = "f32";
  // eto: move each target by patch alignment after the network (eto/matching/patch_alignment.h).
  // On by default: it doubles the 1-px accuracy on held-apart validation pairs
  // (docs/EXPERIMENTS.md); false returns the network's own targets.
  bool align_patches = true;
  PatchAlignmentOptions alignment;
  // eto: thresholds, soft-argmax and segmentation scoring; unset keeps the model's own.
  model::InferenceSettings inference;
  // Match image 0 under several scales / rotations and keep the best view
  // (eto/matching/view_search.h). By default eto's (use auto); the classical methods search only
  // with use on. Match() only, not the Extract/MatchFeatures pair (whose per-image work it
  // would redo per view): that pair matches the one view.
  ViewSearchOptions view_search;
  // A second pass on the pair warped into near alignment by the first pass's homography
  // (eto/matching/rewarp.h), in Match() and MatchFeatures() alike, after the view search if that
  // is on. By default eto's (use auto); the classical methods match once unless use is on.
  RewarpOptions rewarp;
  // Milliseconds a Match() (from its call) or MatchFeatures() (from its images' extraction)
  // may take; 0: no limit. The first pass always runs; a further view of the view search or
  // the rewarp runs only when its predicted cost fits what is left, so a hard pair returns
  // the best pass found in time (eto/matching/time_budget.h). The view search keeps room for
  // the rewarp.
  double time_budget_ms = 0;

  // Throws InvalidInput naming the bad field.
  void Check() const;

  // The options of a preset (MatcherPresets() in eto/matching/settings.h: fast, default,
  // accurate, pose); throws InvalidInput naming the presets for an unknown name.
  static MatcherOptions FromPreset(const std::string& name);
};

// The per-image part of matching, which a matcher can reuse across the pairs an image is in:
// the resized image, plus whatever the method computes from one image alone (keypoints and
// descriptors for the classical methods, backbone features for eto). Made by
// Matcher::Extract and only meaningful to the matcher that made it.
class ImageFeatures {
 public:
  virtual ~ImageFeatures() = default;
  // The image the matcher saw (8-bit, resized per the options) and its transform from
  // original pixels.
  ResizedImage resized;
  cv::Size original_size;
  // Milliseconds Matcher::Extract took (resize included): a time budget's first pass counts it.
  double extract_ms = 0;
  // Memory held, in bytes (for caches).
  virtual size_t Bytes() const { return resized.image.total() * resized.image.elemSize(); }
};

class Matcher {
 public:
  virtual ~Matcher() = default;

  // Matches two images of any size and type ToUint8 accepts. Resizes them per the options,
  // matches (each view of the view search, if on), and maps the keypoints back to original
  // pixel coordinates.
  // Throws InvalidInput for empty or unsupported images.
  Matches Match(const cv::Mat& image0, const cv::Mat& image1);

  // The same in two steps, for callers that match one image against many:
  // MatchFeatures(*Extract(a), *Extract(b)) equals Match(a, b) up to float rounding: Match
  // extracts both images as one pair, which eto's network runs as one batch (ExtractPair).
  std::shared_ptr<const ImageFeatures> Extract(const cv::Mat& image);
  // Both images' extracts as Match() makes them: MatchFeatures(*p[0], *p[1]) equals
  // Match(a, b) for p = ExtractPair(a, b).
  std::array<std::shared_ptr<const ImageFeatures>, 2> ExtractPair(const cv::Mat& image0,
                                                                  const cv::Mat& image1);
  Matches MatchFeatures(const ImageFeatures& features0, const ImageFeatures& features1);

  virtual std::string Name() const = 0;
  const MatcherOptions& options() const { return options_; }

 protected:
  explicit Matcher(const MatcherOptions& options) : options_(options) {}
  // Whether StageUse::kAuto runs the optional stages (view search, rewarp) for this method.
  virtual bool StagesByDefault() const { return false; }
  // Matches two 8-bit (1 or 3 channel) images; keypoints in their own pixel coordinates.
  virtual Matches MatchResized(const cv::Mat& image0, const cv::Mat& image1) = 0;
  // Per-image work on the resized image. The default keeps just the image.
  virtual std::shared_ptr<ImageFeatures> ExtractResized(ResizedImage resized);
  // The same for two images at once (a pair's, or a view's and image 1's). The default
  // extracts each alone.
  virtual std::array<std::shared_ptr<ImageFeatures>, 2> ExtractResizedPair(ResizedImage resized0,
                                                                           ResizedImage resized1);
  // Extract's extra work on an image that several pairs will use (eto: the decoder's terms
  // of the image alone, EtoNetworkImpl::AddDecoderTerms). The default does nothing.
  virtual void PrepareForReuse(ImageFeatures& /*features*/) {}
  // Matches two extracts of this matcher; keypoints in the resized images' pixels. The
  // default runs MatchResized on the two images.
  virtual Matches MatchExtracted(const ImageFeatures& features0, const ImageFeatures& features1);

  MatcherOptions options_;

 private:
  // Whether this matcher runs a stage of the given use (per StagesByDefault()).
  bool Runs(StageUse use) const;
  // ExtractResized of an image already as the matcher should see it (a view, a warp).
  std::shared_ptr<ImageFeatures> ExtractAsIs(const cv::Mat& image);
  // Resized per the options (the resize timed as its own stage).
  ResizedImage Resized(const cv::Mat& image) const;
  // Match() with the view search on; the budget started at the call.
  Matches MatchViews(const cv::Mat& image0, const cv::Mat& image1, PassBudget& budget);
  // MatchFeatures() under a budget whose clock started with the first pass (which it records).
  Matches MatchFeaturesWithin(const ImageFeatures& features0, const ImageFeatures& features1,
                              PassBudget& budget);
  // The rewarp's second pass on two images (the valid parts of resized ones) given the first
  // pass's matches in their pixels: returns the pass it keeps. features1, when given, is
  // image 1's extract (image 1 is not warped).
  // The second pass runs only when it fits `budget`.
  Matches Rewarped(const cv::Mat& image0, const cv::Mat& image1, Matches first,
                   const ImageFeatures* features1, const PassBudget& budget);
};

}  // namespace eto
