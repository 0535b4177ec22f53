#include "eto/geometry/pose.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>

#include <random>

#include "eto/util/check.h"

namespace eto {
namespace {

cv::Matx33d Rodrigues(const cv::Vec3d& r) {
  cv::Matx33d R;
  cv::Rodrigues(r, R);
  return R;
}

// Random 3D points in front of camera 0, seen by two cameras with X1 = R X0 + t.
struct Scene {
  cv::Matx33d K{500, 0, 320, 0, 500, 240, 0, 0, 1};
  cv::Matx33d R = Rodrigues({0.05, -0.2, 0.03});
  cv::Vec3d t{0.8, 0.1, 0.15};
  std::vector<cv::Point2f> p0, p1;

  Scene(int n, float noise_px, double outlier_fraction, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-1, 1), depth(3, 8);
    std::normal_distribution<float> noise(0, noise_px);
    while (static_cast<int>(p0.size()) < n) {
      const cv::Vec3d X0(u(rng) * 3, u(rng) * 2, depth(rng));
      const cv::Vec3d X1 = R * X0 + t;
      const cv::Vec3d a = K * X0, b = K * X1;
      if (X1[2] <= 0) continue;
      p0.emplace_back(a[0] / a[2] + noise(rng), a[1] / a[2] + noise(rng));
      if (u(rng) * 0.5 + 0.5 < outlier_fraction)
        p1.emplace_back(320 + 300 * u(rng), 240 + 220 * u(rng));
      else
        p1.emplace_back(b[0] / b[2] + noise(rng), b[1] / b[2] + noise(rng));
    }
  }
};

TEST(EstimateRelativePose, RecoversSyntheticSceneWithNoiseAndOutliers) {
  const Scene s(400, 0.3f, 0.25, 7);
  for (RobustEstimator e : {RobustEstimator::kRansac, RobustEstimator::kMagsac}) {
    PoseOptions o;
    o.estimator = e;
    o.threshold_px = 1.0;
    const auto pose = EstimateRelativePose(s.p0, s.p1, s.K, s.K, o);
    ASSERT_TRUE(pose.has_value()) << ToString(e);
    EXPECT_LT(RotationErrorDeg(s.R, pose->R), 0.5) << ToString(e);
    EXPECT_LT(TranslationErrorDeg(s.t, pose->t), 2.0) << ToString(e);
    EXPECT_NEAR(cv::norm(pose->t), 1.0, 1e-6);
    EXPECT_GT(pose->num_inliers, 250) << ToString(e);
  }
}

// The true pose puts noise-free correspondences on their epipolar lines; moving a point
// along the image-1 line changes nothing; moving it across by d pixels gives d in image 1
// and about d in image 0 (equal focal lengths, small rotation), so their mean is about d.
TEST(EpipolarErrors, ZeroOnTheLinesAndGrowWithTheDistanceAcross) {
  const Scene s(50, 0.f, 0.0, 3);
  const auto e = EpipolarErrors(s.p0, s.p1, s.K, s.K, s.R, s.t);
  ASSERT_EQ(e.size(), 50u);
  for (double v : e) EXPECT_LT(v, 1e-3);
  const cv::Matx33d tx(0, -s.t[2], s.t[1], s.t[2], 0, -s.t[0], -s.t[1], s.t[0], 0);
  const cv::Matx33d F = s.K.inv().t() * tx * s.R * s.K.inv();
  std::vector<cv::Point2f> along = s.p1, across = s.p1;
  for (size_t i = 0; i < s.p1.size(); ++i) {
    const cv::Vec3d l = F * cv::Vec3d(s.p0[i].x, s.p0[i].y, 1);
    const cv::Point2f n(static_cast<float>(l[0]), static_cast<float>(l[1]));
    const cv::Point2f unit = n / std::hypot(n.x, n.y);
    along[i] += cv::Point2f(-unit.y, unit.x) * 3.f;
    across[i] += unit * 4.f;
  }
  for (double v : EpipolarErrors(s.p0, along, s.K, s.K, s.R, s.t)) EXPECT_LT(v, 1e-2);
  for (double v : EpipolarErrors(s.p0, across, s.K, s.K, s.R, s.t)) EXPECT_NEAR(v, 4.0, 1.0);
  EXPECT_THROW(EpipolarErrors(s.p0, {}, s.K, s.K, s.R, s.t), InvalidInput);
  EXPECT_THROW(EpipolarErrors(s.p0, s.p1, s.K, s.K, s.R, {0, 0, 0}), InvalidInput);
}

TEST(EstimateRelativePose, TooFewPointsGiveNoPose) {
  const Scene s(4, 0.f, 0.0, 1);
  EXPECT_FALSE(EstimateRelativePose(s.p0, s.p1, s.K, s.K, PoseOptions{}).has_value());
}

TEST(PoseErrors, HandComputedValues) {
  const cv::Matx33d I = cv::Matx33d::eye();
  EXPECT_NEAR(RotationErrorDeg(I, Rodrigues({0, 0, 10 * M_PI / 180})), 10.0, 1e-9);
  EXPECT_NEAR(TranslationErrorDeg({1, 0, 0}, {1, 1, 0}), 45.0, 1e-9);
  // The sign of t is ambiguous: opposite directions are a perfect estimate.
  EXPECT_NEAR(TranslationErrorDeg({1, 0, 0}, {-2, 0, 0}), 0.0, 1e-6);
  EXPECT_NEAR(TranslationErrorDeg({1, 0, 0}, {-1, 1, 0}), 45.0, 1e-9);
  EXPECT_NEAR(TranslationErrorDeg({0, 0, 0}, {1, 0, 0}), 0.0, 1e-12);
  EXPECT_NEAR(PoseErrorDeg(I, {1, 0, 0}, Rodrigues({0, 0.05, 0}), {1, 1, 0}), 45.0, 1e-9);
}

}  // namespace
}  // namespace eto
