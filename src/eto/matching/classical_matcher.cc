#include "eto/matching/classical_matcher.h"

#include <opencv2/features2d.hpp>

#include <algorithm>

#include "eto/util/check.h"
#include "eto/util/profile.h"

namespace eto {

namespace {

// Keypoints and descriptors of one image.
struct KeypointFeatures : ImageFeatures {
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  size_t Bytes() const override {
    return ImageFeatures::Bytes() + keypoints.size() * sizeof(cv::KeyPoint) +
           descriptors.total() * descriptors.elemSize();
  }
};

class ClassicalMatcher final : public Matcher {
 public:
  explicit ClassicalMatcher(const MatcherOptions& options) : Matcher(options) {
    const std::string& m = options.method;
    if (m == "sift") {
      detector_ = cv::SIFT::create(options.max_features);
      norm_ = cv::NORM_L2;
      ratio_ = options.ratio;
    } else if (m == "orb") {
      detector_ = cv::ORB::create(options.max_features);
      norm_ = cv::NORM_HAMMING;
      ratio_ = options.orb_ratio;
    } else if (m == "akaze") {
      detector_ = cv::AKAZE::create();
      norm_ = cv::NORM_HAMMING;
      ratio_ = options.ratio;
    } else {
      throw InvalidInput(fmt::format("'{}' is not a classical method (sift, orb, akaze)", m));
    }
  }

  std::string Name() const override { return options_.method; }

 protected:
  Matches MatchResized(const cv::Mat& image0, const cv::Mat& image1) override {
    return MatchExtracted(*ExtractResized({image0, image0.size(), {}}),
                          *ExtractResized({image1, image1.size(), {}}));
  }

  std::shared_ptr<ImageFeatures> ExtractResized(ResizedImage resized) override {
    StageTimer timer("detect");
    auto f = std::make_shared<KeypointFeatures>();
    Detect(resized.image, f->keypoints, f->descriptors);
    f->resized = std::move(resized);
    return f;
  }

  Matches MatchExtracted(const ImageFeatures& features0, const ImageFeatures& features1) override {
    const auto& f0 = dynamic_cast<const KeypointFeatures&>(features0);
    const auto& f1 = dynamic_cast<const KeypointFeatures&>(features1);
    const auto &kp0 = f0.keypoints, &kp1 = f1.keypoints;
    StageTimer timer("descriptor matching");
    Matches out;
    if (kp0.size() < 2 || kp1.size() < 2) return out;

    cv::BFMatcher bf(norm_);
    std::vector<std::vector<cv::DMatch>> knn;
    bf.knnMatch(f0.descriptors, f1.descriptors, knn, 2);
    std::vector<int> reverse;
    if (options_.cross_check) {
      std::vector<cv::DMatch> back;
      bf.match(f1.descriptors, f0.descriptors, back);
      reverse.assign(kp1.size(), -1);
      for (const auto& d : back) reverse[d.queryIdx] = d.trainIdx;
    }
    out.Reserve(knn.size());
    for (const auto& pair : knn) {
      if (pair.size() < 2) continue;
      const cv::DMatch& best = pair[0];
      const float d2 = pair[1].distance;
      const float r = d2 > 0.f ? best.distance / d2 : 1.f;
      if (r >= ratio_) continue;
      if (options_.cross_check && reverse[best.trainIdx] != best.queryIdx) continue;
      out.Add(kp0[best.queryIdx].pt, kp1[best.trainIdx].pt, std::clamp(1.f - r, 0.f, 1.f));
    }
    return out;
  }

 private:
  void Detect(const cv::Mat& image, std::vector<cv::KeyPoint>& kp, cv::Mat& desc) {
    cv::Mat gray = ToGray(image);
    // Too small for any detector's border and patch (ORB and AKAZE assert on a 1-px side):
    // no features, hence no matches, as for a blank image.
    if (std::min(gray.cols, gray.rows) < kMinSide) {
      kp.clear();
      desc.release();
      return;
    }
    detector_->detectAndCompute(gray, cv::noArray(), kp, desc);
    // AKAZE has no feature budget of its own: keep the strongest max_features.
    if (static_cast<int>(kp.size()) > options_.max_features) {
      std::vector<int> order(kp.size());
      for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
      std::partial_sort(order.begin(), order.begin() + options_.max_features, order.end(),
                        [&](int a, int b) { return kp[a].response > kp[b].response; });
      order.resize(options_.max_features);
      std::vector<cv::KeyPoint> kept;
      cv::Mat kept_desc(static_cast<int>(order.size()), desc.cols, desc.type());
      for (size_t i = 0; i < order.size(); ++i) {
        kept.push_back(kp[order[i]]);
        desc.row(order[i]).copyTo(kept_desc.row(static_cast<int>(i)));
      }
      kp.swap(kept);
      desc = kept_desc;
    }
  }

  static constexpr int kMinSide = 16;
  cv::Ptr<cv::Feature2D> detector_;
  int norm_ = cv::NORM_L2;
  float ratio_ = 0.8f;
};

}  // namespace

std::unique_ptr<Matcher> CreateClassicalMatcher(const MatcherOptions& options) {
  return std::make_unique<ClassicalMatcher>(options);
}

}  // namespace eto
