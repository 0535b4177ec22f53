// Patch alignment moves perturbed targets onto the true ones (through a local affine map,
// under a change of gain and bias), leaves untextured patches alone and rejects bad input.
#include "eto/matching/patch_alignment.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "eto/testing/scratch.h"
#include "eto/util/check.h"

namespace eto {
namespace {

cv::Point2f Apply(const cv::Matx33d& H, const cv::Point2f& p) {
  const cv::Vec3d q = H * cv::Vec3d(p.x, p.y, 1.0);
  return {static_cast<float>(q[0] / q[2]), static_cast<float>(q[1] / q[2])};
}

// Matches on a grid of image 0 whose targets are the truth under H plus a random offset of up
// to `perturb_px` in each coordinate.
Matches PerturbedMatches(const cv::Matx33d& H, cv::Size size, float perturb_px,
                         std::vector<cv::Point2f>& truth) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-perturb_px, perturb_px);
  Matches m;
  truth.clear();
  for (int y = 40; y < size.height - 40; y += 16) {
    for (int x = 40; x < size.width - 40; x += 16) {
      const cv::Point2f p0(x + 0.5f, y + 0.5f);
      truth.push_back(Apply(H, p0));
      m.Add(p0, truth.back() + cv::Point2f(u(rng), u(rng)), 1.f);
    }
  }
  return m;
}

double MedianError(const Matches& m, const std::vector<cv::Point2f>& truth) {
  std::vector<double> e;
  for (size_t i = 0; i < m.size(); ++i) e.push_back(cv::norm(m.keypoints1[i] - truth[i]));
  std::nth_element(e.begin(), e.begin() + e.size() / 2, e.end());
  return e[e.size() / 2];
}

TEST(AlignPatches, MovesPerturbedTargetsOntoTheTruthThroughTheLocalAffineMap) {
  // Rotation ~8 degrees, zoom 0.9, sub-pixel shift; image 1 also darker and offset.
  const cv::Matx33d H(0.89, -0.125, 20.3, 0.125, 0.89, -7.6, 0, 0, 1);
  const cv::Size size(320, 240);
  const cv::Mat a = testing::MakeTexturedImage(size, 5);
  cv::Mat b = testing::WarpImage(a, H, size);
  b.convertTo(b, -1, 0.6, 40);
  std::vector<cv::Point2f> truth;
  Matches m = PerturbedMatches(H, size, 2.0f, truth);
  const double before = MedianError(m, truth);
  const std::vector<cv::Matx22f> J(m.size(), cv::Matx22f(0.89f, -0.125f, 0.125f, 0.89f));
  PatchAlignmentOptions o;
  o.min_zncc = -1;  // keep every match, so that they stay beside their truths
  const PatchAlignmentStats s = AlignPatches(a, b, J, m, o);
  EXPECT_GT(before, 1.0);
  EXPECT_LT(MedianError(m, truth), 0.1) << "before " << before;
  EXPECT_GT(s.moved, 0.8 * static_cast<double>(m.size()));
  EXPECT_EQ(s.moved + s.kept, static_cast<int>(m.size()));
  EXPECT_EQ(s.dropped, 0);
  // keypoints0 never move.
  EXPECT_FLOAT_EQ(m.keypoints0[0].x, 40.5f);
}

// A faint texture on a bright ground (a fifth of the contrast, on 0.75; still well above
// min_contrast) aligns as the same texture at full contrast does: the correlation
// ignores gain and bias, and the sums over a patch are taken on values centred on its mean,
// so float arithmetic keeps their precision.
TEST(AlignPatches, AlignsAFaintTextureOnABrightGroundAsAtFullContrast) {
  const cv::Matx33d H(1, 0, 3.3, 0, 1, -2.6, 0, 0, 1);
  const cv::Size size(320, 240);
  const cv::Mat texture = testing::MakeTexturedImage(size, 7);
  std::vector<cv::Point2f> truth;
  const Matches input = PerturbedMatches(H, size, 1.5f, truth);
  PatchAlignmentOptions o;
  o.min_zncc = -1;
  std::vector<Matches> aligned;
  std::vector<PatchAlignmentStats> stats;
  for (const double gain : {1.0, 0.2}) {
    cv::Mat a;
    texture.convertTo(a, CV_32F, gain / 255, gain == 1.0 ? 0.0 : 0.75);
    Matches m = input;
    stats.push_back(AlignPatches(a, testing::WarpImage(a, H, size), {}, m, o));
    aligned.push_back(m);
  }
  EXPECT_GT(MedianError(input, truth), 0.7);
  EXPECT_LT(MedianError(aligned[0], truth), 0.1);
  EXPECT_LT(MedianError(aligned[1], truth), 0.1);
  EXPECT_GT(stats[1].moved, 0.5 * static_cast<double>(input.size()));
  EXPECT_NEAR(stats[1].moved, stats[0].moved, 2);
  EXPECT_LT(MedianError(aligned[1], aligned[0].keypoints1), 0.01);
}

TEST(AlignPatches, EstimatingTheLinearMapRecoversTargetsAWrongJacobianBiases) {
  // Zoom 0.8 and a 14 degree rotation, but the matches' Jacobians say "identity" (a wrong
  // hypothesis): the shift alone aligns distorted patches, the 6-parameter fit the true ones.
  const double c = 0.8 * std::cos(0.245), s = 0.8 * std::sin(0.245);
  const cv::Matx33d H(c, -s, 30.4, s, c, 12.7, 0, 0, 1);
  const cv::Size size(320, 240);
  const cv::Mat a = testing::MakeTexturedImage(size, 11);
  const cv::Mat b = testing::WarpImage(a, H, size);
  std::vector<cv::Point2f> truth;
  const Matches start = PerturbedMatches(H, size, 1.5f, truth);
  PatchAlignmentOptions o;
  o.min_zncc = -1;
  o.radius = 6;
  o.sample_step = 1;
  o.iterations = 10;
  o.estimate_affine = false;
  Matches shift_only = start, affine = start;
  AlignPatches(a, b, {}, shift_only, o);
  o.estimate_affine = true;
  const PatchAlignmentStats st = AlignPatches(a, b, {}, affine, o);
  EXPECT_GT(st.moved, 0.8 * static_cast<double>(start.size()));
  EXPECT_LT(MedianError(affine, truth), 0.15);
  EXPECT_LT(MedianError(affine, truth), 0.5 * MedianError(shift_only, truth))
      << "shift only " << MedianError(shift_only, truth);
}

TEST(AlignPatches, MinZnccDropsWrongMatchesOnly) {
  const cv::Matx33d H(1.02, 0.03, 5.2, -0.03, 1.02, 3.7, 0, 0, 1);
  const cv::Size size(320, 240);
  const cv::Mat a = testing::MakeTexturedImage(size, 8);
  const cv::Mat b = testing::WarpImage(a, H, size);
  std::vector<cv::Point2f> truth;
  Matches m = PerturbedMatches(H, size, 1.0f, truth);
  const size_t right = m.size();
  // Wrong matches: targets 25 px off, beyond what alignment may move.
  for (size_t i = 0; i < 10; ++i) m.Add(m.keypoints0[i], truth[i] + cv::Point2f(25, -18), 1.f);
  PatchAlignmentOptions o;
  o.min_zncc = 0.6;
  const PatchAlignmentStats s = AlignPatches(a, b, {}, m, o);
  ASSERT_EQ(m.size(), right + 10 - s.dropped);
  int wrong_left = 0, right_left = 0;
  for (size_t i = 0; i < m.size(); ++i) {
    const double e = cv::norm(m.keypoints1[i] - Apply(H, m.keypoints0[i]));
    (e < 1.5 ? right_left : wrong_left) += 1;  // right ones: at most 1 px per axis off
  }
  // ZNCC is a test, not an oracle: most wrong matches go, almost every right one stays.
  EXPECT_LE(wrong_left, 2);
  EXPECT_GE(right_left, 0.95 * static_cast<double>(right));
}

TEST(AlignPatches, LeavesUntexturedPatchesAndBordersAlone) {
  const cv::Mat flat(120, 160, CV_8UC3, cv::Scalar(90, 100, 110));
  Matches m;
  m.Add({60, 60}, {61.3f, 59.2f}, 1.f);
  m.Add({2, 2}, {2, 2}, 1.f);  // the patch would leave the image
  const Matches before = m;
  const PatchAlignmentStats s = AlignPatches(flat, flat, {}, m);
  EXPECT_EQ(s.moved, 0);
  EXPECT_EQ(s.kept, 2);
  EXPECT_EQ(m.keypoints1, before.keypoints1);
  Matches none;
  EXPECT_EQ(AlignPatches(flat, flat, {}, none).kept, 0);
}

// keep_unaligned false drops what alignment left where it was (a flat half of the image, the
// border) and keeps exactly the matches it moved, where it moved them.
TEST(AlignPatches, DropsTheUnalignedMatchesWhenAsked) {
  const cv::Matx33d H(1, 0, 2.4, 0, 1, -1.7, 0, 0, 1);
  const cv::Size size(320, 240);
  cv::Mat a = testing::MakeTexturedImage(size, 6);
  a(cv::Rect(160, 0, 160, 240)).setTo(cv::Scalar::all(128));  // the right half flat
  const cv::Mat b = testing::WarpImage(a, H, size);
  std::vector<cv::Point2f> truth;
  const Matches all = PerturbedMatches(H, size, 1.0f, truth);
  PatchAlignmentOptions o;
  o.min_zncc = -1;
  Matches kept = all;
  const PatchAlignmentStats by_default = AlignPatches(a, b, {}, kept, o);
  ASSERT_EQ(kept.size(), all.size());
  ASSERT_GT(by_default.kept, 0);
  ASSERT_GT(by_default.moved, 0);
  Matches moved;
  for (size_t i = 0; i < all.size(); ++i)
    if (kept.keypoints1[i] != all.keypoints1[i])
      moved.Add(kept.keypoints0[i], kept.keypoints1[i], kept.confidence[i]);
  o.keep_unaligned = false;
  Matches dropped = all;
  const PatchAlignmentStats s = AlignPatches(a, b, {}, dropped, o);
  EXPECT_EQ(s.dropped, by_default.kept);
  EXPECT_EQ(s.moved, by_default.moved);
  EXPECT_EQ(dropped.keypoints0, moved.keypoints0);
  EXPECT_EQ(dropped.keypoints1, moved.keypoints1);
  for (const auto& p : dropped.keypoints0) EXPECT_LT(p.x, 160.f + o.radius);  // on the texture
}

TEST(AlignPatches, RejectsBadInput) {
  const cv::Mat a = testing::MakeTexturedImage({64, 64}, 1);
  Matches m;
  m.Add({30, 30}, {30, 30}, 1.f);
  EXPECT_THROW(AlignPatches(a, a, std::vector<cv::Matx22f>(2), m), InvalidInput);
  EXPECT_THROW(AlignPatches(cv::Mat(), a, {}, m), InvalidInput);
  PatchAlignmentOptions o;
  o.radius = 0;
  EXPECT_THROW(AlignPatches(a, a, {}, m, o), InvalidInput);
  o = {};
  o.max_shift_px = -1;
  EXPECT_THROW(o.Check(), InvalidInput);
  o = {};
  o.affine_damping = -0.5;
  EXPECT_THROW(o.Check(), InvalidInput);
  o = {};
  o.sample_step = 5;  // does not divide the radius
  EXPECT_THROW(o.Check(), InvalidInput);
}

}  // namespace
}  // namespace eto
