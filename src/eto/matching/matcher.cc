#include "eto/matching/matcher.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>

#include "eto/geometry/homography.h"
#include "eto/util/check.h"
#include "eto/util/profile.h"
#include "eto/util/runtime.h"
#include "eto/util/timer.h"

namespace eto {

namespace {

// An image already as the matcher should see it (a view, a warp).
ResizedImage AsIs(const cv::Mat& image) { return {image, image.size(), ImageTransform{}}; }

void MapToOriginal(std::vector<cv::Point2f>& points, const ImageTransform& t) {
  if (t.IsIdentity()) return;
  for (auto& p : points) {
    const cv::Point2d q = t.ToOriginal(cv::Point2d(p.x, p.y));
    p = cv::Point2f(static_cast<float>(q.x), static_cast<float>(q.y));
  }
}

// Points of a view back in the pixels of the image it was made from.
void MapFromView(std::vector<cv::Point2f>& points, const ImageView& view) {
  const cv::Matx33d back = view.from_image.inv();
  for (auto& p : points) p = cv::Point2f(ApplyHomography(back, p));
}

// Keeps the matches whose flag is set.
void KeepFlagged(Matches& m, const std::vector<bool>& keep) {
  Matches kept;
  kept.Reserve(m.size());
  for (size_t i = 0; i < m.size(); ++i)
    if (keep[i]) kept.Add(m.keypoints0[i], m.keypoints1[i], m.confidence[i]);
  m = std::move(kept);
}

// Views smaller than this (shorter side, pixels) are skipped: nothing left to match.
constexpr int kMinViewSide = 32;

}  // namespace

void MatcherOptions::Check() const {
  resize.Check();
  ETO_REQUIRE(max_features >= 8 && max_features <= 1000000,
              "max_features must be between 8 and 1000000, got {}", max_features);
  ETO_REQUIRE(ratio > 0.f && ratio <= 1.f, "ratio must be in (0, 1], got {}", ratio);
  ETO_REQUIRE(orb_ratio > 0.f && orb_ratio <= 1.f, "orb_ratio must be in (0, 1], got {}",
              orb_ratio);
  ETO_REQUIRE(dtype == "f32" || dtype == "bf16", "dtype must be f32 or bf16, got '{}'", dtype);
  ETO_REQUIRE(std::isfinite(time_budget_ms) && time_budget_ms >= 0 && time_budget_ms <= 1e7,
              "time_budget_ms must be between 0 (no limit) and 1e7 milliseconds, got {}",
              time_budget_ms);
  inference.Check();
  view_search.Check();
  rewarp.Check();
}

Matches Matcher::Match(const cv::Mat& image0, const cv::Mat& image1) {
  ETO_REQUIRE(!image0.empty(), "image 0 is empty");
  ETO_REQUIRE(!image1.empty(), "image 1 is empty");
  AdaptThreadsToLoad();
  PassBudget budget(options_.time_budget_ms);
  if (options_.view_search.HasViews() && Runs(options_.view_search.use))
    return MatchViews(image0, image1, budget);
  const auto features = ExtractPair(image0, image1);
  return MatchFeaturesWithin(*features[0], *features[1], budget);
}

ResizedImage Matcher::Resized(const cv::Mat& image) const {
  StageTimer resize("resize");
  return ResizeImage(ToUint8(image), options_.resize);
}

std::shared_ptr<const ImageFeatures> Matcher::Extract(const cv::Mat& image) {
  ETO_REQUIRE(!image.empty(), "the image is empty");
  const Timer clock;
  auto features = ExtractResized(Resized(image));
  PrepareForReuse(*features);
  features->original_size = image.size();
  features->extract_ms = clock.ElapsedMs();
  return features;
}

std::array<std::shared_ptr<const ImageFeatures>, 2> Matcher::ExtractPair(const cv::Mat& image0,
                                                                         const cv::Mat& image1) {
  ETO_REQUIRE(!image0.empty(), "image 0 is empty");
  ETO_REQUIRE(!image1.empty(), "image 1 is empty");
  const Timer clock;
  auto features = ExtractResizedPair(Resized(image0), Resized(image1));
  // The pair's time, shared: a time budget charges the sum.
  const double half_ms = clock.ElapsedMs() / 2;
  features[0]->original_size = image0.size();
  features[1]->original_size = image1.size();
  features[0]->extract_ms = features[1]->extract_ms = half_ms;
  return {features[0], features[1]};
}

Matches Matcher::MatchViews(const cv::Mat& image0, const cv::Mat& image1, PassBudget& budget) {
  const ViewSearchOptions& s = options_.view_search;
  const ResizedImage r0 = Resized(image0), r1 = Resized(image1);
  struct View {
    int rotation;
    double scale, tilt, direction;
  };
  std::vector<View> views;  // in search order: the untilted views first (ViewSearchOptions)
  for (const bool tilted : {false, true})
    for (int rotation : s.rotations)
      for (double scale : s.scales)
        for (double tilt : s.tilts) {
          if ((tilt != 1.0) != tilted) continue;
          if (tilt == 1.0) {  // no tilt has no direction: one view
            views.push_back({rotation, scale, tilt, 0.0});
            continue;
          }
          for (double direction : s.tilt_directions)
            views.push_back({rotation, scale, tilt, direction});
        }
  // Image 1 is only ever shrunk or narrowed, never turned: one view (and its features) per
  // (scale, narrowing, direction).
  struct Image1View {
    ImageView view;
    std::shared_ptr<ImageFeatures> features;  // made once the view is big enough to match
  };
  std::map<std::tuple<double, double, double>, Image1View> image1_views;
  // The view search keeps room for the rewarp, predicted as a pass over the whole pair.
  const double pair_pixels = static_cast<double>(r0.Valid().total() + r1.Valid().total());
  const double reserve = Runs(options_.rewarp.use) ? pair_pixels : 0.0;
  Matches best;
  int best_inliers = -1;
  bool first = true;
  for (const auto& [rotation, scale, tilt, direction] : views) {
    const double started_ms = first ? 0.0 : budget.ElapsedMs();
    const double scale1 = std::min(1.0, 1.0 / scale), narrow1 = std::min(1.0, tilt);
    const double direction1 = narrow1 < 1 ? direction : 0.0;
    StageTimer search("view search");
    auto [it, made] = image1_views.try_emplace({scale1, narrow1, direction1});
    if (made) it->second.view = MakeView(r1.Valid(), scale1, 0, narrow1, direction1);
    Image1View& i1 = it->second;
    const ImageView& v1 = i1.view;
    const ImageView v0 =
        MakeView(r0.Valid(), std::min(1.0, scale), rotation, std::min(1.0, 1.0 / tilt), direction);
    if (std::min({v0.image.cols, v0.image.rows, v1.image.cols, v1.image.rows}) < kMinViewSide)
      continue;
    const double pixels = static_cast<double>(v0.image.total() + v1.image.total());
    if (!first && !budget.Fits(pixels, reserve)) {
      CountEvent("views over the time budget");
      continue;
    }
    search.Stop();
    CountEvent("views");
    std::shared_ptr<ImageFeatures> features0;
    if (i1.features) {
      features0 = ExtractAsIs(v0.image);
    } else {  // as a pair, so that the first view is the plain pass
      auto both = ExtractResizedPair(AsIs(v0.image), AsIs(v1.image));
      features0 = std::move(both[0]);
      i1.features = std::move(both[1]);
    }
    Matches m = MatchExtracted(*features0, *i1.features);
    StageTimer check("view search");
    MapFromView(m.keypoints0, v0);  // into the resized images' pixels
    MapFromView(m.keypoints1, v1);
    const int inliers = FundamentalInliers(m.keypoints0, m.keypoints1, s.ransac_px);
    const bool accepted = inliers >= s.min_inliers &&
                          inliers >= s.accept_inlier_ratio * static_cast<double>(m.size());
    if (inliers > best_inliers) {
      best_inliers = inliers;
      best = std::move(m);
    }
    // The first pass counts from the call: its resize is part of it.
    budget.Record(pixels, budget.ElapsedMs() - started_ms);
    first = false;
    if (accepted) break;
  }
  if (Runs(options_.rewarp.use)) {
    // Image 1's unshrunk view is image 1 itself: its features, if made, serve the rewarp.
    const auto unshrunk = image1_views.find({1.0, 1.0, 0.0});
    const ImageFeatures* features1 =
        unshrunk == image1_views.end() ? nullptr : unshrunk->second.features.get();
    best = Rewarped(r0.Valid(), r1.Valid(), std::move(best), features1, budget);
  }
  MapToOriginal(best.keypoints0, r0.transform);
  MapToOriginal(best.keypoints1, r1.transform);
  return best;
}

Matches Matcher::MatchFeatures(const ImageFeatures& features0, const ImageFeatures& features1) {
  AdaptThreadsToLoad();
  PassBudget budget(options_.time_budget_ms);
  budget.Charge(features0.extract_ms + features1.extract_ms);
  return MatchFeaturesWithin(features0, features1, budget);
}

Matches Matcher::MatchFeaturesWithin(const ImageFeatures& features0, const ImageFeatures& features1,
                                     PassBudget& budget) {
  Matches m = MatchExtracted(features0, features1);
  const double pixels =
      static_cast<double>(features0.resized.Valid().total() + features1.resized.Valid().total());
  budget.Record(pixels, budget.ElapsedMs());
  if (Runs(options_.rewarp.use))
    m = Rewarped(features0.resized.Valid(), features1.resized.Valid(), std::move(m), &features1,
                 budget);
  MapToOriginal(m.keypoints0, features0.resized.transform);
  MapToOriginal(m.keypoints1, features1.resized.transform);
  return m;
}

bool Matcher::Runs(StageUse use) const {
  return use == StageUse::kOn || (use == StageUse::kAuto && StagesByDefault());
}

Matches Matcher::Rewarped(const cv::Mat& image0, const cv::Mat& image1, Matches first,
                          const ImageFeatures* features1, const PassBudget& budget) {
  const RewarpOptions& o = options_.rewarp;
  StageTimer planning("rewarp");
  const std::optional<RewarpPlan> plan =
      PlanRewarp(first.keypoints0, first.keypoints1, image0.size(), o);
  if (!plan) return first;
  if (!budget.Fits(static_cast<double>(image0.total() + image1.total()))) {
    CountEvent("rewarps over the time budget");
    return first;
  }
  const ImageView view = WarpView(image0, plan->H, image1.size());
  planning.Stop();
  CountEvent("rewarps");
  std::shared_ptr<ImageFeatures> made;  // image 1's extract, when not given
  if (!features1) {
    made = ExtractAsIs(image1);
    features1 = made.get();
  }
  Matches second = MatchExtracted(*ExtractAsIs(view.image), *features1);
  StageTimer comparing("rewarp");
  // Image 0's keypoints back in its own pixels; those off it matched the black surround (or
  // the edge of the warp) and go.
  MapFromView(second.keypoints0, view);
  std::vector<bool> inside(second.size());
  for (size_t i = 0; i < second.size(); ++i) {
    const cv::Point2f& p = second.keypoints0[i];
    inside[i] = p.x >= 0 && p.y >= 0 && p.x <= image0.cols - 1 && p.y <= image0.rows - 1;
  }
  KeepFlagged(second, inside);
  const bool planar = plan->inliers >= o.planar_share * static_cast<double>(first.size());
  const double compare_px = planar ? o.compare_px : o.ransac_px;
  if (FundamentalInliers(second.keypoints0, second.keypoints1, compare_px) <=
      FundamentalInliers(first.keypoints0, first.keypoints1, compare_px))
    return first;
  return second;
}

std::shared_ptr<ImageFeatures> Matcher::ExtractAsIs(const cv::Mat& image) {
  return ExtractResized(AsIs(image));
}

std::shared_ptr<ImageFeatures> Matcher::ExtractResized(ResizedImage resized) {
  auto features = std::make_shared<ImageFeatures>();
  features->resized = std::move(resized);
  return features;
}

std::array<std::shared_ptr<ImageFeatures>, 2> Matcher::ExtractResizedPair(ResizedImage resized0,
                                                                          ResizedImage resized1) {
  return {ExtractResized(std::move(resized0)), ExtractResized(std::move(resized1))};
}

Matches Matcher::MatchExtracted(const ImageFeatures& features0, const ImageFeatures& features1) {
  return MatchResized(features0.resized.image, features1.resized.image);
}

}  // namespace eto
