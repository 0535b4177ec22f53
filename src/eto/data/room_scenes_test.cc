// Generated rooms: their views agree with their own depth and poses, through the same loader
// and ground truth training uses, and their two pair lists describe the same pairs.
#include "eto/data/room_scenes.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include <opencv2/imgproc.hpp>

#include "eto/data/colmap_model.h"
#include "eto/data/depth_pairs.h"
#include "eto/data/ground_truth.h"
#include "eto/data/pairs.h"
#include "eto/testing/scratch.h"
#include "eto/util/error.h"

namespace eto::data {
namespace {

std::vector<cv::Mat> Photos() {
  std::vector<cv::Mat> photos;
  for (uint64_t k = 0; k < 3; ++k) photos.push_back(testing::MakeTexturedImage({200, 160}, 40 + k));
  return photos;
}

RoomOptions SmallRooms() {
  RoomOptions o;
  o.width = 160;
  o.height = 128;
  o.views = 4;
  o.min_overlap = 0.2;
  o.texels_min = 60;  // coarse texture, so that 160x120 views resolve it
  o.texels_max = 80;
  o.plain_share = 0;
  return o;
}

TEST(RoomScenes, RoomsAreDrawnFromSeedAndIndexAlone) {
  const RoomOptions o = SmallRooms();
  const RoomScene a = RenderRoom(Photos(), 3, o), b = RenderRoom(Photos(), 3, o);
  const RoomScene c = RenderRoom(Photos(), 4, o);
  ASSERT_EQ(a.views.size(), 4u);
  EXPECT_EQ(cv::norm(a.views[1].colour, b.views[1].colour, cv::NORM_INF), 0.0);
  EXPECT_EQ(a.pairs, b.pairs);
  EXPECT_GT(cv::norm(a.views[1].colour, c.views[1].colour, cv::NORM_L1), 0.0);
  for (const RoomView& v : a.views) {
    double lo, hi;
    cv::minMaxLoc(v.depth, &lo, &hi);
    EXPECT_GT(lo, 0.0);   // a closed room: every ray hits a face
    EXPECT_LT(hi, 12.0);  // within the largest room's diagonal
  }
  for (double ov : a.overlaps) {
    EXPECT_GE(ov, o.min_overlap);
    EXPECT_LE(ov, o.max_overlap);
  }
}

// Camera degradations change the pixels only: the same room (geometry, depth, poses, pairs)
// with blurred, noisier views; the same draw every time.
TEST(RoomScenes, CameraDegradationsBlurTheViewsAndLeaveTheRoomAlone) {
  const RoomOptions sharp = SmallRooms();
  RoomOptions o = sharp;
  o.defocus_max = 3;
  o.motion_blur_max = 12;
  o.noise_max = 4;
  const RoomScene a = RenderRoom(Photos(), 2, sharp), b = RenderRoom(Photos(), 2, o);
  const RoomScene b2 = RenderRoom(Photos(), 2, o);
  ASSERT_EQ(a.views.size(), b.views.size());
  EXPECT_EQ(a.pairs, b.pairs);
  const auto sharpness = [](const cv::Mat& colour) {  // mean gradient magnitude
    cv::Mat gray, gx, gy;
    cv::cvtColor(colour, gray, cv::COLOR_BGR2GRAY);
    cv::Sobel(gray, gx, CV_32F, 1, 0);
    cv::Sobel(gray, gy, CV_32F, 0, 1);
    return cv::mean(cv::abs(gx) + cv::abs(gy))[0];
  };
  double sharp_sum = 0, degraded_sum = 0;
  for (size_t v = 0; v < a.views.size(); ++v) {
    EXPECT_EQ(cv::norm(a.views[v].depth, b.views[v].depth, cv::NORM_INF), 0.0);
    EXPECT_EQ(a.views[v].cam_to_world, b.views[v].cam_to_world);
    EXPECT_EQ(cv::norm(b.views[v].colour, b2.views[v].colour, cv::NORM_INF), 0.0);
    // Brightness is kept: blur and zero-mean noise move the mean colour little.
    EXPECT_NEAR(cv::mean(a.views[v].colour)[1], cv::mean(b.views[v].colour)[1], 4.0);
    sharp_sum += sharpness(a.views[v].colour);
    degraded_sum += sharpness(b.views[v].colour);
  }
  EXPECT_LT(degraded_sum, 0.9 * sharp_sum);
  o.motion_blur_max = -1;
  EXPECT_THROW(o.Check(), InvalidInput);
}

// Written rooms read back with ScanNetPairs and DepthGroundTruth (as `eto train` reads
// them): the colour of image 0 at a point equals image 1's at its true target, and not at a
// target moved by a few pixels.
TEST(RoomScenes, WrittenRoomsAgreeWithTheirDepthAndPoses) {
  const std::string root = testing::ScratchDir();
  const RoomOptions o = SmallRooms();
  const int written = WriteRooms(Photos(), root, 0, 3, o);
  ASSERT_GT(written, 0);
  const ScanNetPairs pairs(root, root + "/pairs.txt");
  ASSERT_EQ(pairs.size(), static_cast<size_t>(written));
  const std::vector<PosePair> eval = ReadPosePairs(root + "/pairs_with_gt.txt");
  ASSERT_EQ(eval.size(), static_cast<size_t>(written));

  PairOptions po;
  po.width = o.width;
  po.height = o.height;
  po.photometric = PhotometricOptions{0, 0, 0, 0, 0, 0.3};
  std::vector<int64_t> all(written);
  for (int i = 0; i < written; ++i) all[i] = i;
  const DepthPairBatch b = pairs.Load(all, po, 0);
  // The evaluation list's pose is the training layout's.
  for (int i = 0; i < written; ++i)
    for (int r = 0; r < 3; ++r) {
      EXPECT_NEAR(b.T_0to1[i][r][3].item<float>(), eval[i].t[r], 1e-4);
      for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(b.T_0to1[i][r][c].item<float>(), eval[i].R(r, c), 1e-4);
    }

  // Each room's COLMAP model gives the same intrinsics and poses as the evaluation list.
  size_t checked = 0;
  for (int room = 0; room < 3; ++room) {
    const std::string dir = fmt::format("{}/room_{:05d}", root, room);
    const ColmapModel model = ReadColmapModel(dir + "/sparse");
    const auto names = ReadNamePairs(dir + "/pairs.txt");
    const auto from_model = PosePairsFromModel(model, names, dir);
    for (const PosePair& p : from_model) {
      const auto same = std::find_if(eval.begin(), eval.end(), [&](const PosePair& e) {
        return std::filesystem::path(e.image0) == std::filesystem::path(p.image0) &&
               std::filesystem::path(e.image1) == std::filesystem::path(p.image1);
      });
      ASSERT_NE(same, eval.end()) << p.image0 << " " << p.image1;
      EXPECT_LT(cv::norm(p.K0 - same->K0), 1e-5);
      EXPECT_LT(cv::norm(p.R - same->R), 1e-6);
      EXPECT_LT(cv::norm(p.t - same->t), 1e-6);
      ++checked;
    }
  }
  EXPECT_EQ(checked, static_cast<size_t>(written));

  std::vector<float> grid;
  for (int y = 4; y < o.height; y += 6)
    for (int x = 4; x < o.width; x += 6) grid.insert(grid.end(), {float(x), float(y)});
  const int64_t n = static_cast<int64_t>(grid.size() / 2);
  const auto points =
      torch::from_blob(grid.data(), {1, n, 2}, torch::kFloat).repeat({written, 1, 1});
  const DepthGroundTruth gt(b.depth0, b.depth1, b.K0, b.K1, b.T_0to1);
  const auto [targets, valid] = gt.Map(points);
  const auto gray = [](const torch::Tensor& images) { return images.mean(1); };  // [B, H, W]
  const torch::Tensor g0 = gray(b.image0), g1 = gray(b.image1);
  double right = 0, wrong = 0;
  int count = 0;
  for (int i = 0; i < written; ++i) {
    for (int64_t k = 0; k < n; ++k) {
      if (!valid[i][k].item<bool>()) continue;
      const int x1 = static_cast<int>(std::lround(targets[i][k][0].item<float>()));
      const int y1 = static_cast<int>(std::lround(targets[i][k][1].item<float>()));
      if (x1 < 0 || y1 < 0 || x1 + 4 >= o.width || y1 >= o.height) continue;
      const float v0 =
          g0[i][static_cast<int>(grid[2 * k + 1])][static_cast<int>(grid[2 * k])].item<float>();
      right += std::abs(v0 - g1[i][y1][x1].item<float>());
      wrong += std::abs(v0 - g1[i][y1][x1 + 4].item<float>());
      ++count;
    }
  }
  ASSERT_GT(count, 100);
  right /= count;
  wrong /= count;
  EXPECT_LT(right, 0.06) << "mean |difference| at the true targets";
  EXPECT_GT(wrong, 2.0 * right) << "targets 4 px off must disagree more";
}

TEST(RoomScenes, BadOptionsAreRefusedWithTheirName) {
  RoomOptions o = SmallRooms();
  o.views = 1;
  EXPECT_THROW(o.Check(), InvalidInput);
  o = SmallRooms();
  o.min_overlap = 0.9;
  o.max_overlap = 0.5;
  EXPECT_THROW(o.Check(), InvalidInput);
  o = SmallRooms();
  o.box_max = 5;
  EXPECT_THROW(o.Check(), InvalidInput);
  EXPECT_THROW(RenderRoom({}, 0, SmallRooms()), InvalidInput);
}

}  // namespace
}  // namespace eto::data
