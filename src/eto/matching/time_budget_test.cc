// The time budget: its predictions follow what the passes cost, and a matcher whose passes
// take a known time runs only the further views and rewarps that fit, finishing within 10 % of
// the budget.
#include "eto/matching/time_budget.h"

#include <gtest/gtest.h>

#include <chrono>
#include <random>
#include <thread>

#include "eto/matching/matcher.h"
#include "eto/testing/scratch.h"
#include "eto/util/error.h"
#include "eto/util/timer.h"

namespace eto {
namespace {

TEST(PassBudget, PredictsFromTheCostliestPassAndKeepsTheReserve) {
  double now = 0;
  PassBudget budget(100, [&] { return now; });
  EXPECT_FALSE(budget.Fits(1000));  // nothing recorded: no prediction
  now = 40;
  budget.Record(1000, 40);
  EXPECT_DOUBLE_EQ(budget.Predict(1000), 40);
  EXPECT_DOUBLE_EQ(budget.Predict(500), 20);
  EXPECT_DOUBLE_EQ(budget.Predict(100), PassBudget::kMinShare * 40);  // fixed costs
  EXPECT_TRUE(budget.Fits(1000));                                     // 40 + 1.05 * 40 <= 100
  EXPECT_FALSE(budget.Fits(1000, 1000));  // ... but not with a second pass kept in reserve
  EXPECT_TRUE(budget.Fits(500, 500));     // 40 + 1.05 * (20 + 20)
  now = 60;
  EXPECT_FALSE(budget.Fits(1000));
  // A costlier pass per pixel raises every later prediction.
  budget.Record(100, 10);
  EXPECT_DOUBLE_EQ(budget.Predict(1000), 100);
  // Time spent before the clock started counts.
  PassBudget charged(100, [&] { return now; });
  charged.Charge(50);
  EXPECT_DOUBLE_EQ(charged.ElapsedMs(), 50);
  // No budget: everything fits, recorded or not.
  PassBudget none(0, [&] { return now; });
  EXPECT_FALSE(none.Limited());
  EXPECT_TRUE(none.Fits(1e12));
}

// A matcher whose pass takes kFullPassMs for a pair of full-size images (less for shrunk
// views, in proportion to their pixels) and counts its passes. Its matches are random points
// (no view is ever accepted, there is nothing to rewarp), or, with `zoomed`, a 1.5x zoom about
// the centre (a rewarp is planned).
class SlowMatcher : public Matcher {
 public:
  static constexpr double kFullPassMs = 100;
  SlowMatcher(const MatcherOptions& o, cv::Size size, bool zoomed)
      : Matcher(o), full_pixels_(2.0 * size.area()), zoomed_(zoomed) {}
  std::string Name() const override { return "slow"; }
  int passes = 0;

 protected:
  Matches MatchResized(const cv::Mat& image0, const cv::Mat& image1) override {
    ++passes;
    const double pixels = static_cast<double>(image0.total() + image1.total());
    std::this_thread::sleep_for(
        std::chrono::duration<double, std::milli>(kFullPassMs * pixels / full_pixels_));
    std::mt19937 rng(passes);
    std::uniform_real_distribution<float> x0(0, image0.cols - 1), y0(0, image0.rows - 1);
    std::uniform_real_distribution<float> x1(0, image1.cols - 1), y1(0, image1.rows - 1);
    const cv::Point2f c(image1.cols / 2.f, image1.rows / 2.f);
    Matches m;
    for (int i = 0; i < 100; ++i) {
      const cv::Point2f p(x0(rng), y0(rng));
      if (zoomed_)
        m.Add(p, c + 1.5f * (p - c), 1.f);
      else
        m.Add(p, cv::Point2f(x1(rng), y1(rng)), 1.f);
    }
    return m;
  }

 private:
  double full_pixels_;
  bool zoomed_;
};

TEST(TimeBudget, TheViewSearchRunsTheViewsThatFitAndStopsWithinTheBudget) {
  const cv::Size size(320, 240);
  const cv::Mat a = testing::MakeTexturedImage(size, 1), b = testing::MakeTexturedImage(size, 2);
  MatcherOptions o;
  o.view_search.use = StageUse::kOn;  // 6 views: 3 rotations x 2 scales
  o.rewarp.use = StageUse::kOff;
  SlowMatcher unlimited(o, size, false);
  unlimited.Match(a, b);
  EXPECT_EQ(unlimited.passes, 6);
  for (const double budget_ms : {60.0, 250.0, 400.0}) {
    o.time_budget_ms = budget_ms;
    SlowMatcher limited(o, size, false);
    const Timer clock;
    const Matches m = limited.Match(a, b);
    const double ms = clock.ElapsedMs();
    EXPECT_EQ(m.size(), 100u);
    if (budget_ms < SlowMatcher::kFullPassMs) {
      EXPECT_EQ(limited.passes, 1) << "a budget below one pass runs the first pass alone";
      continue;
    }
    EXPECT_LE(ms, 1.1 * budget_ms) << limited.passes << " passes";
    EXPECT_GE(limited.passes, 2);
    EXPECT_LT(limited.passes, 6);
  }
}

TEST(TimeBudget, TheRewarpRunsOnlyWhenItFits) {
  const cv::Size size(320, 240);
  const cv::Mat a = testing::MakeTexturedImage(size, 3), b = testing::MakeTexturedImage(size, 4);
  MatcherOptions o;
  o.view_search.use = StageUse::kOff;
  o.rewarp.use = StageUse::kOn;
  for (const bool two_steps : {false, true}) {
    for (const auto& [budget_ms, passes] : {std::pair{0.0, 2}, {150.0, 1}, {300.0, 2}}) {
      o.time_budget_ms = budget_ms;
      SlowMatcher matcher(o, size, true);
      const Timer clock;
      if (two_steps)
        matcher.MatchFeatures(*matcher.Extract(a), *matcher.Extract(b));
      else
        matcher.Match(a, b);
      EXPECT_EQ(matcher.passes, passes) << "budget " << budget_ms << " ms";
      if (budget_ms > 0) EXPECT_LE(clock.ElapsedMs(), 1.1 * budget_ms);
    }
  }
}

TEST(TimeBudget, OptionsRefuseANegativeOrEndlessBudget) {
  MatcherOptions o;
  o.time_budget_ms = -1;
  EXPECT_THROW(o.Check(), InvalidInput);
  o.time_budget_ms = std::numeric_limits<double>::infinity();
  EXPECT_THROW(o.Check(), InvalidInput);
  o.time_budget_ms = 250;
  EXPECT_NO_THROW(o.Check());
}

}  // namespace
}  // namespace eto
