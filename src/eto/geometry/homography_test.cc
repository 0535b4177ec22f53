#include "eto/geometry/homography.h"

#include <gtest/gtest.h>

#include <random>

#include "eto/util/check.h"

namespace eto {
namespace {

const cv::Matx33d kH(0.9, 0.12, 30.0, -0.08, 1.05, 12.0, 1e-4, -2e-4, 1.0);

TEST(MeanCornerError, ZeroForEqualAndShiftForTranslation) {
  EXPECT_NEAR(MeanCornerError(kH, kH * 3.0, {640, 480}), 0.0, 1e-9);  // scale-invariant
  const cv::Matx33d shift(1, 0, 2.0, 0, 1, 0, 0, 0, 1);
  EXPECT_NEAR(MeanCornerError(shift, cv::Matx33d::eye(), {640, 480}), 2.0, 1e-12);
  // Scaling about the origin by 2: corners (0,0), (9,0), (9,9), (0,9) move by 0, 9, 12.73, 9.
  const cv::Matx33d scale(2, 0, 0, 0, 2, 0, 0, 0, 1);
  EXPECT_NEAR(MeanCornerError(scale, cv::Matx33d::eye(), {10, 10}),
              (0.0 + 9.0 + 9.0 * std::sqrt(2.0) + 9.0) / 4.0, 1e-12);
}

TEST(EstimateHomography, RecoversKnownHomographyDespiteOutliers) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> ux(0, 640), uy(0, 480);
  std::normal_distribution<float> noise(0, 0.2f);
  std::vector<cv::Point2f> p0, p1;
  for (int i = 0; i < 300; ++i) {
    const cv::Point2f a(ux(rng), uy(rng));
    cv::Point2d b = ApplyHomography(kH, a);
    if (i % 3 == 0) b = {ux(rng), uy(rng)};  // a third are outliers
    p0.push_back(a);
    p1.push_back(cv::Point2f(b.x + noise(rng), b.y + noise(rng)));
  }
  for (RobustEstimator e : {RobustEstimator::kRansac, RobustEstimator::kMagsac}) {
    HomographyOptions o;
    o.estimator = e;
    o.threshold_px = 1.0;
    const auto fit = EstimateHomography(p0, p1, o);
    ASSERT_TRUE(fit.has_value()) << ToString(e);
    EXPECT_LT(MeanCornerError(fit->H, kH, {640, 480}), 0.5) << ToString(e);
    EXPECT_NEAR(fit->num_inliers, 200, 10) << ToString(e);
    EXPECT_DOUBLE_EQ(fit->H(2, 2), 1.0);
  }
}

TEST(EstimateHomography, DegenerateInputsGiveNoModel) {
  HomographyOptions o;
  EXPECT_FALSE(EstimateHomography({{0, 0}, {1, 1}}, {{0, 0}, {1, 1}}, o).has_value());
  std::vector<cv::Point2f> line;
  for (int i = 0; i < 20; ++i) line.emplace_back(i, 2 * i);
  EXPECT_FALSE(EstimateHomography(line, line, o).has_value());
  o.threshold_px = -1;
  EXPECT_THROW(EstimateHomography(line, line, o), InvalidInput);
  EXPECT_THROW(ParseRobustEstimator("lmeds"), InvalidInput);
}

TEST(TransferErrors, MeasuresDistanceUnderGroundTruth) {
  const cv::Point2d q = ApplyHomography(kH, {100, 50});
  const auto e = TransferErrors(kH, {{100, 50}, {100, 50}},
                                {cv::Point2f(q.x, q.y), cv::Point2f(q.x + 3, q.y + 4)});
  EXPECT_NEAR(e[0], 0.0, 1e-4);
  EXPECT_NEAR(e[1], 5.0, 1e-4);
}

}  // namespace
}  // namespace eto
