#include "eto/core/matcher.h"

#include "eto/util/check.h"

namespace eto {

namespace {

void MapToOriginal(std::vector<cv::Point2f>& points, const ImageTransform& t) {
  if (t.IsIdentity()) return;
  for (auto& p : points) {
    const cv::Point2d q = t.ToOriginal(cv::Point2d(p.x, p.y));
    p = cv::Point2f(static_cast<float>(q.x), static_cast<float>(q.y));
  }
}

}  // namespace

void MatcherOptions::Check() const {
  resize.Check();
  ETO_REQUIRE(max_features >= 8 && max_features <= 1000000,
              "max_features must be between 8 and 1000000, got {}", max_features);
  ETO_REQUIRE(ratio > 0.f && ratio <= 1.f, "ratio must be in (0, 1], got {}", ratio);
  ETO_REQUIRE(orb_ratio > 0.f && orb_ratio <= 1.f, "orb_ratio must be in (0, 1], got {}",
              orb_ratio);
  ETO_REQUIRE(dtype == "f32" || dtype == "bf16", "dtype must be f32 or bf16, got '{}'", dtype);
  ETO_REQUIRE(coarse_threshold < 1.f && fine_threshold < 1.f,
              "confidence thresholds must be below 1 (negative: the model's own)");
  ETO_REQUIRE(peak_radius <= 7,
              "peak_radius must be at most 7 cells (negative: the model's own), got {}",
              peak_radius);
}

Matches Matcher::Match(const cv::Mat& image0, const cv::Mat& image1) {
  ETO_REQUIRE(!image0.empty(), "image 0 is empty");
  ETO_REQUIRE(!image1.empty(), "image 1 is empty");
  return MatchFeatures(*Extract(image0), *Extract(image1));
}

std::shared_ptr<const ImageFeatures> Matcher::Extract(const cv::Mat& image) {
  ETO_REQUIRE(!image.empty(), "the image is empty");
  auto features = ExtractResized(ResizeImage(ToUint8(image), options_.resize));
  features->original_size = image.size();
  return features;
}

Matches Matcher::MatchFeatures(const ImageFeatures& features0, const ImageFeatures& features1) {
  Matches m = MatchExtracted(features0, features1);
  MapToOriginal(m.keypoints0, features0.resized.transform);
  MapToOriginal(m.keypoints1, features1.resized.transform);
  return m;
}

std::shared_ptr<ImageFeatures> Matcher::ExtractResized(ResizedImage resized) {
  auto features = std::make_shared<ImageFeatures>();
  features->resized = std::move(resized);
  return features;
}

Matches Matcher::MatchExtracted(const ImageFeatures& features0, const ImageFeatures& features1) {
  return MatchResized(features0.resized.image, features1.resized.image);
}

}  // namespace eto
