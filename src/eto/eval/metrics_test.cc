#include "eto/eval/metrics.h"

#include <gtest/gtest.h>

#include <limits>

#include "eto/util/check.h"

namespace eto {
namespace {

TEST(CumulativeAuc, HandComputedValues) {
  // Errors {1, 2, inf, 4} with threshold 4 (n = 4):
  // curve (0,0) -> (1,.25) -> (2,.5), then flat at .5 until 4 (4 is not < 4).
  // area = .125 + .375 + 2 * .5 = 1.5 -> AUC = 1.5 / 4 = .375.
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_NEAR(CumulativeAuc({4, inf, 2, 1}, 4.0), 0.375, 1e-12);
  // Threshold 10: adds (4, .75) then flat to 10: .125 + .375 + (.5+.75)/2*2 + .75*6 = 6.25.
  EXPECT_NEAR(CumulativeAuc({1, 2, inf, 4}, 10.0), 0.625, 1e-12);
  EXPECT_NEAR(CumulativeAuc({0, 0}, 5.0), 1.0, 1e-12);
  EXPECT_NEAR(CumulativeAuc({inf, inf}, 5.0), 0.0, 1e-12);
  EXPECT_NEAR(CumulativeAuc({}, 5.0), 0.0, 1e-12);
  // One error at half the threshold: triangle then flat: (.5*2.5 + 2.5) / 5 = .75.
  EXPECT_NEAR(CumulativeAuc({2.5}, 5.0), 0.75, 1e-12);
}

TEST(Metrics, FractionAndMedian) {
  EXPECT_DOUBLE_EQ(FractionBelow({0.5, 1.0, 2.0, 0.1}, 1.0), 0.5);
  EXPECT_DOUBLE_EQ(FractionBelow({}, 1.0), 0.0);
  EXPECT_DOUBLE_EQ(Median({3, 1, 2}), 2.0);
  EXPECT_DOUBLE_EQ(Median({4, 1, 3, 2}), 2.5);
  EXPECT_DOUBLE_EQ(Median({}), 0.0);
}

TEST(Metrics, QuantileInterpolatesLikeNumpy) {
  EXPECT_DOUBLE_EQ(Quantile({3, 1, 2}, 0.5), 2.0);
  EXPECT_DOUBLE_EQ(Quantile({4, 1, 3, 2}, 0.5), 2.5);
  EXPECT_DOUBLE_EQ(Quantile({1, 2, 3, 4, 5, 6, 7, 8, 9, 10}, 0.9), 9.1);  // numpy: 9.1
  EXPECT_DOUBLE_EQ(Quantile({5}, 0.9), 5.0);
  EXPECT_DOUBLE_EQ(Quantile({2, 1}, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(Quantile({2, 1}, 1.0), 2.0);
  EXPECT_DOUBLE_EQ(Quantile({}, 0.9), 0.0);
  EXPECT_THROW(Quantile({1, 2}, 1.5), InvalidInput);
}

}  // namespace
}  // namespace eto
