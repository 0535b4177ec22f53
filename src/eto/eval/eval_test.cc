// The evaluation harnesses on generated data: a homography benchmark made of warped
// textured images, and a pose benchmark answered by a matcher that knows the 3D scene.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include <nlohmann/json.hpp>
#include <limits>
#include <random>

#include "eto/eval/homography_eval.h"
#include "eto/eval/metrics.h"
#include "eto/eval/pose_eval.h"
#include "eto/geometry/homography.h"
#include "eto/matching/factory.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto {
namespace {

TEST(EvaluateHomography, SiftSolvesGeneratedBenchmarkAtProtocolResolution) {
  const std::string dir = testing::ScratchDir();
  // 800x600 originals: the protocol resizes to 640, so the GT must be rescaled correctly.
  const cv::Matx33d H[2] = {{0.9, -0.1, 60, 0.1, 0.95, 10, 1e-4, 0, 1},
                            {1.1, 0.05, -30, -0.05, 1.05, -20, 0, 1e-4, 1}};
  std::string list;
  for (int i = 0; i < 2; ++i) {
    const cv::Mat a = testing::MakeTexturedImage({800, 600}, 20 + i);
    cv::imwrite(fmt::format("{}/a{}.png", dir, i), a);
    cv::imwrite(fmt::format("{}/b{}.png", dir, i), testing::WarpImage(a, H[i], {800, 600}));
    list += fmt::format("a{}.png b{}.png {} {} {} {} {} {} {} {} {} g{}\n", i, i, H[i](0, 0),
                        H[i](0, 1), H[i](0, 2), H[i](1, 0), H[i](1, 1), H[i](1, 2), H[i](2, 0),
                        H[i](2, 1), H[i](2, 2), i);
  }
  WriteFileAtomic(dir + "/pairs.txt", list);
  MatcherOptions mo;
  mo.method = "sift";
  mo.resize = ResizeOptions{};
  auto sift = CreateMatcher(mo);
  HomographyEvalOptions eo;
  eo.homography.threshold_px = 1.0;
  const HomographyEvalReport r = EvaluateHomography(*sift, ReadHomographyPairs(dir + "/pairs.txt"),
                                                    eo, /*show_progress=*/false);
  ASSERT_EQ(r.per_pair.size(), 2u);
  for (const auto& row : r.per_pair) EXPECT_LT(row.corner_error, 1.0) << row.name0;
  EXPECT_DOUBLE_EQ(r.overall.corner_accuracy.at(3.0), 100.0);
  EXPECT_GT(r.overall.point_accuracy, 70.0);
  EXPECT_EQ(r.groups.size(), 2u);

  const nlohmann::json j = ToJson(r);
  EXPECT_EQ(j["method"], "sift");
  EXPECT_EQ(j["pairs"], 2);
  EXPECT_DOUBLE_EQ(j["corner_acc"]["3"].get<double>(), 100.0);
  EXPECT_TRUE(j.contains("point_acc_1px"));
  EXPECT_TRUE(j.contains("median_ms"));
  EXPECT_EQ(j["per_pair"].size(), 2u);
  EXPECT_EQ(j["per_pair"][0]["image0"], "a0.png");
  EXPECT_NE(FormatTable(r).find("ALL"), std::string::npos);
}

// Returns the projections of a fixed 3D point cloud, in the pixels of the images it gets
// (whatever their resolution), for cameras with the given full-resolution intrinsics.
class SceneMatcher : public Matcher {
 public:
  // fail: no matches; wrong_share: that share of the targets moved 40 px down (off their
  // epipolar lines).
  SceneMatcher(cv::Matx33d K, cv::Size full, cv::Matx33d R, cv::Vec3d t, bool fail,
               double wrong_share = 0)
      : Matcher(MatcherOptions{}),
        K_(K),
        full_(full),
        R_(R),
        t_(t),
        fail_(fail),
        wrong_share_(wrong_share) {
    options_.resize = ResizeOptions{};
  }
  std::string Name() const override { return "scene"; }

 protected:
  Matches MatchResized(const cv::Mat& image0, const cv::Mat&) override {
    Matches m;
    if (fail_) return m;
    // Intrinsics at this resolution, pixel centres at integers.
    const double sx = static_cast<double>(image0.cols) / full_.width;
    const double sy = static_cast<double>(image0.rows) / full_.height;
    const cv::Matx33d K(K_(0, 0) * sx, 0, (K_(0, 2) + 0.5) * sx - 0.5, 0, K_(1, 1) * sy,
                        (K_(1, 2) + 0.5) * sy - 0.5, 0, 0, 1);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-1, 1), depth(2, 6);
    for (int i = 0; i < 300; ++i) {
      const cv::Vec3d X0(u(rng) * 2, u(rng) * 1.5, depth(rng));
      const cv::Vec3d a = K * X0, b = K * (R_ * X0 + t_);
      const float wrong = i < wrong_share_ * 300 ? 40.f : 0.f;
      m.Add(cv::Point2f(a[0] / a[2], a[1] / a[2]), cv::Point2f(b[0] / b[2], b[1] / b[2] + wrong),
            1.f);
    }
    return m;
  }

 private:
  cv::Matx33d K_;
  cv::Size full_;
  cv::Matx33d R_;
  cv::Vec3d t_;
  bool fail_;
  double wrong_share_;
};

TEST(EvaluatePose, ScalesIntrinsicsWithTheImagesAndScoresAuc) {
  const std::string dir = testing::ScratchDir();
  cv::imwrite(dir + "/0.png", cv::Mat(968, 1296, CV_8U, cv::Scalar(0)));
  cv::imwrite(dir + "/1.png", cv::Mat(968, 1296, CV_8U, cv::Scalar(0)));
  const cv::Matx33d K(1160, 0, 650, 0, 1160, 484, 0, 0, 1);
  cv::Matx33d R;
  cv::Rodrigues(cv::Vec3d(0.1, -0.3, 0.05), R);
  const cv::Vec3d t(0.6, -0.1, 0.2);
  std::string line = "0.png 1.png 0 0";
  for (int k = 0; k < 2; ++k)
    for (int i = 0; i < 9; ++i) line += fmt::format(" {}", K.val[i]);
  for (int r = 0; r < 3; ++r)
    line += fmt::format(" {:.17g} {:.17g} {:.17g} {:.17g}", R(r, 0), R(r, 1), R(r, 2), t[r]);
  line += " 0 0 0 1\n";
  WriteFileAtomic(dir + "/pairs.txt", line + line);
  const auto pairs = ReadPosePairs(dir + "/pairs.txt");

  PoseEvalOptions o;  // 640x480, as LoFTR / SuperGlue
  SceneMatcher good(K, {1296, 968}, R, t, false);
  const PoseEvalReport r = EvaluatePose(good, pairs, o, false);
  for (const auto& row : r.per_pair) EXPECT_LT(row.pose_error, 0.1);
  EXPECT_GT(r.auc.at(5.0), 98.0);
  EXPECT_DOUBLE_EQ(r.precision.at(1.0), 100.0);  // true matches lie on their epipolar lines
  EXPECT_DOUBLE_EQ(r.per_pair[1].precision.at(5.0), 100.0);
  // A quarter of the targets off their lines: the precision says so, whatever RANSAC finds.
  SceneMatcher quarter(K, {1296, 968}, R, t, false, 0.25);
  const PoseEvalReport q = EvaluatePose(quarter, pairs, o, false);
  EXPECT_NEAR(q.precision.at(5.0), 75.0, 2.0);
  EXPECT_NE(FormatTable(q).find("P@5px"), std::string::npos);

  SceneMatcher none(K, {1296, 968}, R, t, true);
  const PoseEvalReport f = EvaluatePose(none, pairs, o, false);
  EXPECT_DOUBLE_EQ(f.auc.at(20.0), 0.0);
  const nlohmann::json j = ToJson(f);
  EXPECT_TRUE(j["per_pair"][0]["pose_error_deg"].is_null());
  EXPECT_DOUBLE_EQ(j["auc"]["20"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(j["epipolar_precision"]["1"].get<double>(), 0.0);  // no matches: 0
  EXPECT_DOUBLE_EQ(j["per_pair"][0]["epipolar_precision"]["5"].get<double>(), 0.0);
  EXPECT_EQ(j["pairs"], 2);

  // Pairs without translation (a pure rotation) have no epipolar lines: the precision columns
  // stay, reading n/a (null in JSON), instead of vanishing from the table.
  std::string still = "0.png 1.png 0 0";
  for (int k = 0; k < 2; ++k)
    for (int i = 0; i < 9; ++i) still += fmt::format(" {}", K.val[i]);
  for (int r = 0; r < 3; ++r)
    still += fmt::format(" {:.17g} {:.17g} {:.17g} 0", R(r, 0), R(r, 1), R(r, 2));
  WriteFileAtomic(dir + "/rotation.txt", still + " 0 0 0 1\n");
  const PoseEvalReport rot = EvaluatePose(none, ReadPosePairs(dir + "/rotation.txt"), o, false);
  EXPECT_NE(FormatTable(rot).find("P@5px"), std::string::npos) << FormatTable(rot);
  EXPECT_NE(FormatTable(rot).find("n/a"), std::string::npos) << FormatTable(rot);
  EXPECT_TRUE(ToJson(rot)["epipolar_precision"]["1"].is_null());
}

// Pooled figures are those of all the scenes' pairs together: AUC over every error, the
// precision averaged over the pairs that have one, the median over every time.
TEST(EvaluatePose, PooledReportSummarisesEveryPair) {
  const auto row = [](double error, double ms, int matches, double p1) {
    PosePairResult r;
    r.pose_error = error;
    r.match_ms = ms;
    r.num_matches = matches;
    if (p1 >= 0) r.precision = {{1.0, p1}, {5.0, p1 + 10}};
    return r;
  };
  PoseEvalReport a, b;
  a.method = b.method = "sift";
  a.per_pair = {row(1.0, 10, 100, 50), row(30.0, 20, 50, 20)};
  b.per_pair = {row(std::numeric_limits<double>::infinity(), 40, 0, 0), row(4.0, 30, 10, -1)};
  Summarize(a);
  Summarize(b);
  const PoseEvalReport pooled = PoolPoseReports({a, b});
  ASSERT_EQ(pooled.per_pair.size(), 4u);
  const std::vector<double> errors = {1.0, 30.0, std::numeric_limits<double>::infinity(), 4.0};
  for (double t : {5.0, 10.0, 20.0})
    EXPECT_DOUBLE_EQ(pooled.auc.at(t), 100.0 * CumulativeAuc(errors, t));
  EXPECT_DOUBLE_EQ(pooled.precision.at(1.0), (50.0 + 20.0 + 0.0) / 3);  // 3 pairs have one
  EXPECT_DOUBLE_EQ(pooled.median_ms, 25.0);
  EXPECT_DOUBLE_EQ(pooled.mean_matches, 40.0);
  EXPECT_DOUBLE_EQ(a.precision.at(5.0), 45.0);
  EXPECT_THROW(PoolPoseReports({}), InvalidInput);
}

}  // namespace
}  // namespace eto
