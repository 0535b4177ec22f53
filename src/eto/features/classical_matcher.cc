#include "eto/features/classical_matcher.h"

#include <opencv2/features2d.hpp>

#include <algorithm>

#include "eto/util/check.h"

namespace eto {

namespace {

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
    std::vector<cv::KeyPoint> kp0, kp1;
    cv::Mat desc0, desc1;
    Detect(image0, kp0, desc0);
    Detect(image1, kp1, desc1);
    Matches out;
    if (kp0.size() < 2 || kp1.size() < 2) return out;

    cv::BFMatcher bf(norm_);
    std::vector<std::vector<cv::DMatch>> knn;
    bf.knnMatch(desc0, desc1, knn, 2);
    std::vector<int> reverse;
    if (options_.cross_check) {
      std::vector<cv::DMatch> back;
      bf.match(desc1, desc0, back);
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

  cv::Ptr<cv::Feature2D> detector_;
  int norm_ = cv::NORM_L2;
  float ratio_ = 0.8f;
};

}  // namespace

std::unique_ptr<Matcher> CreateClassicalMatcher(const MatcherOptions& options) {
  return std::make_unique<ClassicalMatcher>(options);
}

}  // namespace eto
