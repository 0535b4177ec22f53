// Depth + pose ground truth on a generated scene: two textured planes (a wall and a nearer
// square occluder) rendered from two known cameras, written in ScanNet's layout.
#include "eto/data/ground_truth.h"

#include <gtest/gtest.h>

#include <opencv2/hdf.hpp>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>

#include <fmt/format.h>

#include "eto/data/depth_pairs.h"
#include "eto/testing/scene.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto::data {
namespace {

constexpr int kW = testing::kSceneWidth, kH = testing::kSceneHeight;

TEST(DepthGroundTruth, ReprojectsAndRejectsOccludedPointsOnAGeneratedScene) {
  const std::string root = testing::ScratchDir();
  const cv::Matx44d pose0 = cv::Matx44d::eye();
  const cv::Matx44d pose1 = testing::WriteTwoViewScene(root, "scene0000_00");
  const cv::Matx33d kK = testing::SceneIntrinsics();

  const ScanNetPairs pairs(root, root + "/pairs.txt");
  PairOptions o;
  o.width = kW;
  o.height = kH;
  o.photometric = PhotometricOptions{0, 0, 0, 0, 0, 0.3};
  const DepthPairBatch b = pairs.Load({0}, o, 1);
  ASSERT_EQ(b.depth0.sizes(), (torch::IntArrayRef{1, kH, kW}));
  EXPECT_NEAR(b.K0[0][0][0].item<float>(), 150.f, 1e-4);
  const DepthGroundTruth gt(b.depth0, b.depth1, b.K0, b.K1, b.T_0to1);

  // Every pixel: compare with the analytic answer.
  const cv::Matx44d T = pose1.inv() * pose0;
  int checked = 0, occluded = 0, wrong = 0;
  std::vector<float> pts;
  for (int y = 2; y < kH; y += 4)
    for (int x = 2; x < kW; x += 4) pts.insert(pts.end(), {float(x), float(y)});
  const auto p = torch::from_blob(pts.data(), {1, (long)pts.size() / 2, 2}, torch::kFloat).clone();
  const auto [q, valid] = gt.Map(p);
  for (int64_t i = 0; i < p.size(1); ++i) {
    const double u = pts[2 * i], v = pts[2 * i + 1];
    const testing::SceneHit h0 = testing::CastRay(pose0, u, v);
    const cv::Vec4d X1 = T * cv::Vec4d(h0.X[0], h0.X[1], h0.X[2], 1);
    const cv::Vec3d x1 = kK * cv::Vec3d(X1[0], X1[1], X1[2]);
    const double u1 = x1[0] / x1[2], v1 = x1[1] / x1[2];
    const bool inside = u1 >= -0.5 && u1 <= kW - 0.5 && v1 >= -0.5 && v1 <= kH - 0.5;
    const bool visible =
        inside && std::abs(testing::CastRay(pose1, u1, v1).depth - X1[2]) < 0.05 * X1[2];
    if (!valid[0][i].item<bool>()) {
      occluded += inside && !visible;
      wrong += visible;  // a visible point must be valid...
      continue;
    }
    ++checked;
    wrong += !visible;
    // ...and land where the analytic projection does (depth is stored in whole mm).
    EXPECT_NEAR(q[0][i][0].item<float>(), u1, 0.05) << u << "," << v;
    EXPECT_NEAR(q[0][i][1].item<float>(), v1, 0.05) << u << "," << v;
  }
  EXPECT_GT(checked, 500);
  EXPECT_GT(occluded, 10);  // the occluder hides part of the wall from camera 1
  // Pixels at depth edges can go either way with nearest lookups; allow a handful.
  EXPECT_LE(wrong, 8);
}

TEST(ScanNetPairs, MissingFilesAndBadLinesAreReported) {
  const std::string root = testing::ScratchDir();
  WriteFileAtomic(root + "/pairs.txt", "sceneX 0 1\n");
  try {
    ScanNetPairs(root, root + "/pairs.txt");
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("pairs.txt:1:"), std::string::npos) << e.what();
  }
  WriteFileAtomic(root + "/bad.txt", "sceneX 0\n");
  EXPECT_THROW(ScanNetPairs(root, root + "/bad.txt"), InvalidInput);
}

// The sparse truth of a posed scene (COLMAP layout: points with tracks, no depth maps) agrees
// with the dense truth of the same generated scene wherever it is known, covers what the
// points cover, and knows nothing of the wall the occluder hides from camera 1.
TEST(ColmapScenePairs, SparseTruthAgreesWithTheDenseTruthOfAGeneratedScene) {
  const std::string dense_root = testing::ScratchDir(), sparse_root = testing::ScratchDir();
  testing::WriteTwoViewScene(dense_root, "room");
  testing::WriteTwoViewScene(sparse_root, "room", testing::SceneLayout::kColmap);
  const auto dense = OpenDepthPairs("scannet", dense_root, dense_root + "/pairs.txt");
  const auto sparse = OpenDepthPairs("colmap", sparse_root, sparse_root + "/pairs.txt");
  EXPECT_FALSE(dense->Sparse());
  ASSERT_TRUE(sparse->Sparse());
  PairOptions o;
  o.width = kW;
  o.height = kH;
  o.photometric = PhotometricOptions{0, 0, 0, 0, 0, 0.3};
  const DepthPairBatch a = dense->Load({0}, o, 3), b = sparse->Load({0}, o, 3);
  EXPECT_TRUE(torch::equal(a.image0, b.image0));
  EXPECT_TRUE(torch::allclose(a.K1, b.K1, 1e-6, 1e-6));
  EXPECT_TRUE(torch::allclose(a.T_0to1, b.T_0to1, 1e-5, 1e-5));
  const DepthGroundTruth full(a.depth0, a.depth1, a.K0, a.K1, a.T_0to1);
  const DepthGroundTruth known(b.depth0, b.depth1, b.K0, b.K1, b.T_0to1, 0.1, false);
  EXPECT_FALSE(known.Complete());
  std::vector<float> pts;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) pts.insert(pts.end(), {float(x), float(y)});
  const auto p = torch::from_blob(pts.data(), {1, (long)pts.size() / 2, 2}, torch::kFloat).clone();
  const auto [q_full, v_full] = full.Map(p);
  const auto [q_known, v_known] = known.Map(p);
  const auto both = v_full & v_known;
  const int64_t n_known = v_known.sum().item<int64_t>(), n_full = v_full.sum().item<int64_t>();
  // Points every 6 px, each known within 4 px: most of what the dense truth knows.
  EXPECT_GT(n_known, n_full / 2);
  // Known only where the dense truth knows too (a handful of pixels at the occluder's edge,
  // nearer to a wall point than to any occluder point, may not).
  EXPECT_GE(both.sum().item<int64_t>(), n_known * 98 / 100);
  const auto err = (q_full - q_known).norm(2, -1).masked_select(both);
  // Both planes face camera 0, so the truth is exact (the dense one to whole mm), except at the
  // occluder's edge: a pixel whose window holds points of the far surface only takes their
  // depth (50 of 17520 pixels here).
  EXPECT_LT((err > 0.1).sum().item<int64_t>(), n_known / 100);
  // The wall behind the occluder, seen by camera 0 only: its points have no track in camera 1.
  int hidden = 0, hidden_known = 0;
  for (int64_t i = 0; i < p.size(1); ++i) {
    const double u = pts[2 * i], v = pts[2 * i + 1];
    if (v_full[0][i].item<bool>() || u < 8 || u > kW - 9 || v < 8 || v > kH - 9) continue;
    const auto hit = testing::CastRay(cv::Matx44d::eye(), u, v);
    if (hit.depth < 5) continue;  // the occluder itself
    ++hidden;
    hidden_known += v_known[0][i].item<bool>();
  }
  EXPECT_GT(hidden, 20);
  EXPECT_LE(hidden_known, hidden / 20);  // (next to the occlusion's edge, a visible point's depth)
}

// Image 1 turned and zoomed by the view augmentation still shows, at the true targets, what
// image 0 shows at the queries; the targets move with the image (its K is A K).
TEST(ColmapScenePairs, TurnedAndZoomedImageOneKeepsItsTruth) {
  const std::string root = testing::ScratchDir();
  testing::WriteTwoViewScene(root, "room", testing::SceneLayout::kColmap);
  const auto pairs = OpenDepthPairs("colmap", root, root + "/pairs.txt");
  PairOptions o;
  o.width = kW;
  o.height = kH;
  o.in_channels = 1;
  o.photometric = PhotometricOptions{0, 0, 0, 0, 0, 0.3};
  ViewAugmentOptions views;
  views.probability = 1;
  views.rotation_deg = 180;
  views.zoom_max = 1.5;
  const DepthPairBatch plain = pairs->Load({0}, o, 5);
  std::vector<float> pts;
  for (int y = 4; y < kH; y += 3)
    for (int x = 4; x < kW; x += 3) pts.insert(pts.end(), {float(x), float(y)});
  const auto p = torch::from_blob(pts.data(), {1, (long)pts.size() / 2, 2}, torch::kFloat).clone();
  const auto sample = [](const torch::Tensor& image, const torch::Tensor& xy) {
    const float w = image.size(3), h = image.size(2);
    const auto g =
        torch::stack({xy.select(-1, 0) * 2 / (w - 1) - 1, xy.select(-1, 1) * 2 / (h - 1) - 1}, -1);
    return torch::nn::functional::grid_sample(
               image, g.unsqueeze(1),
               torch::nn::functional::GridSampleFuncOptions().align_corners(true))
        .view({-1});
  };
  // At the true targets image 1 shows what image 0 shows at the queries, and not 3 px off.
  const auto check = [&](const DepthPairBatch& b, const std::string& what) {
    const DepthGroundTruth gt(b.depth0, b.depth1, b.K0, b.K1, b.T_0to1, 0.1, false);
    const auto [q, valid] = gt.Map(p);
    ASSERT_GT(valid.sum().item<int64_t>(), 100) << what;
    const auto v0 = sample(b.image0, p).masked_select(valid.view({-1}));
    const auto v1 = sample(b.image1, q).masked_select(valid.view({-1}));
    const auto shifted = sample(b.image1, q + 3.0).masked_select(valid.view({-1}));
    const double at_truth = (v0 - v1).abs().mean().item<double>();
    EXPECT_LT(at_truth, 0.06) << what;
    EXPECT_LT(3 * at_truth, (v0 - shifted).abs().mean().item<double>()) << what;
  };
  int turned = 0;
  for (uint64_t seed = 0; seed < 4; ++seed) {
    const DepthPairBatch b = pairs->Load({0}, o, seed, torch::kCPU, views);
    EXPECT_TRUE(torch::equal(b.image0, plain.image0));
    turned += !torch::allclose(b.K1, plain.K1);
    check(b, fmt::format("seed {}", seed));
  }
  EXPECT_EQ(turned, 4);
  // A canvas of another shape (portrait, the views landscape): both views turned a quarter
  // and cropped onto it, K following.
  o.width = 96;
  o.height = 128;
  const DepthPairBatch portrait = pairs->Load({0}, o, 9);
  ASSERT_EQ(portrait.image0.sizes(), (torch::IntArrayRef{1, 1, 128, 96}));
  check(portrait, "portrait canvas");
  views.zoom_max = 0.5;
  EXPECT_THROW(views.Check(), InvalidInput);
}

// The same scene in MegaDepth's layout (HDF5 depth, 38-token pair list with K and T) loads
// exactly as it does in ScanNet's (PNG millimetres, pose files).
TEST(MegaDepthPairs, LoadTheSameBatchAsTheScanNetLayout) {
  const std::string scannet = testing::ScratchDir(), megadepth = testing::ScratchDir();
  testing::WriteTwoViewScene(scannet, "scene0000_00");
  testing::WriteTwoViewScene(megadepth, "0015", testing::SceneLayout::kMegaDepth);
  const auto a = OpenDepthPairs("scannet", scannet, scannet + "/pairs.txt");
  const auto b = OpenDepthPairs("megadepth", megadepth, megadepth + "/pairs.txt");
  ASSERT_EQ(b->size(), 1u);
  PairOptions o;
  o.width = 96;  // resized, not the stored 160 x 128: K and depth follow the resize
  o.height = 64;
  const DepthPairBatch x = a->Load({0}, o, 7), y = b->Load({0}, o, 7);
  EXPECT_TRUE(torch::equal(x.image0, y.image0));
  EXPECT_TRUE(torch::equal(x.image1, y.image1));
  EXPECT_TRUE(torch::equal(x.depth0, y.depth0));
  EXPECT_TRUE(torch::equal(x.depth1, y.depth1));
  EXPECT_TRUE(torch::allclose(x.K0, y.K0, 1e-6, 1e-6));
  EXPECT_TRUE(torch::allclose(x.K1, y.K1, 1e-6, 1e-6));
  EXPECT_TRUE(torch::allclose(x.T_0to1, y.T_0to1, 1e-5, 1e-5));
  EXPECT_NEAR(y.K0[0][0][0].item<float>(), 150.f * 96 / 160, 1e-4);
  EXPECT_GT((y.depth0 > 0).sum().item<int64_t>(), 96 * 64 / 2);
  EXPECT_EQ(MegaDepthPairs::DepthPath("a/0015/dense0/imgs/x.y.jpg"), "a/0015/dense0/depths/x.y.h5");
  EXPECT_THROW(MegaDepthPairs::DepthPath("a/0015/x.jpg"), InvalidInput);
  EXPECT_THROW(OpenDepthPairs("kitti", scannet, scannet + "/pairs.txt"), InvalidInput);
}

TEST(MegaDepthPairs, BadListsAndDepthFilesAreReported) {
  const std::string root = testing::ScratchDir();
  testing::WriteTwoViewScene(root, "0015", testing::SceneLayout::kMegaDepth);
  const std::string line = ReadFile(root + "/pairs.txt", "pairs");
  const auto expect_error = [&](const std::string& list, const std::string& needle) {
    WriteFileAtomic(root + "/edited.txt", list);
    try {
      MegaDepthPairs pairs(root, root + "/edited.txt");
      PairOptions o;
      o.width = 64;
      o.height = 64;
      pairs.Load({0}, o, 1);
      ADD_FAILURE() << "no error for " << needle;
    } catch (const InvalidInput& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  std::string rotated = line;
  rotated.replace(rotated.find(" 0 0 "), 5, " 1 0 ");
  expect_error(rotated, "unrotated");
  std::string missing = line;
  missing.replace(missing.find("imgs/10.png"), 11, "imgs/11.png");
  expect_error(missing, "does not exist");
  expect_error("0015/dense0/imgs/0.png 0015/dense0/imgs/10.png 0 0\n", "edited.txt:1:");
  // A depth file without the 'depth' dataset, and one of the wrong size.
  const std::string depth0 = root + "/0015/dense0/depths/0.h5";
  const auto rewrite = [&](const std::string& dataset) {
    std::filesystem::remove(depth0);
    const cv::Ptr<cv::hdf::HDF5> h5 = cv::hdf::open(depth0);
    h5->dscreate(8, 8, CV_32F, dataset);
    h5->dswrite(cv::Mat::ones(8, 8, CV_32F), dataset);
    h5->close();
  };
  rewrite("other");
  expect_error(line, "no dataset 'depth'");
  rewrite("depth");
  expect_error(line, "same size");
  WriteFileAtomic(root + "/0015/dense0/depths/0.h5", "not hdf5");
  expect_error(line, "cannot read the depth map");
}

TEST(HomographyGroundTruth, MapsAndFlagsOutsidePoints) {
  const auto H = torch::tensor({{1.0f, 0.f, 10.f}, {0.f, 1.f, 0.f}, {0.f, 0.f, 1.f}}).unsqueeze(0);
  const HomographyGroundTruth gt(H, {20, 20});
  const auto [q, valid] = gt.Map(torch::tensor({{{0.f, 0.f}, {15.f, 5.f}}}));
  EXPECT_FLOAT_EQ(q[0][0][0].item<float>(), 10.f);
  EXPECT_TRUE(valid[0][0].item<bool>());
  EXPECT_FALSE(valid[0][1].item<bool>());  // x = 25 is outside 20 columns
}

TEST(LayeredGroundTruth, ForegroundBackgroundEdgeAndOcclusion) {
  // Background moves +5 px in x, a square foreground [20, 29]^2 moves +20 px.
  const auto shift = [](float dx) {
    return torch::tensor({{1.0f, 0.f, dx}, {0.f, 1.f, 0.f}, {0.f, 0.f, 1.f}}).unsqueeze(0);
  };
  auto mask0 = torch::zeros({1, 60, 60}), mask1 = torch::zeros({1, 60, 60});
  mask0.slice(1, 20, 30).slice(2, 20, 30).fill_(1.0);
  mask0.slice(1, 20, 30).select(2, 30).fill_(0.5);  // antialiased right edge
  mask1.slice(1, 20, 30).slice(2, 40, 50).fill_(1.0);
  const LayeredGroundTruth gt(shift(5), shift(20), mask0, mask1);
  const auto [q, valid] =
      gt.Map(torch::tensor({{{25.f, 25.f}, {5.f, 5.f}, {30.f, 25.f}, {38.f, 25.f}, {58.f, 5.f}}}));
  EXPECT_FLOAT_EQ(q[0][0][0].item<float>(), 45.f);  // foreground: +20
  EXPECT_TRUE(valid[0][0].item<bool>());
  EXPECT_FLOAT_EQ(q[0][1][0].item<float>(), 10.f);  // background: +5
  EXPECT_TRUE(valid[0][1].item<bool>());
  EXPECT_FALSE(valid[0][2].item<bool>());  // on the foreground's edge
  EXPECT_FALSE(valid[0][3].item<bool>());  // background hidden by the foreground in image 1
  EXPECT_FALSE(valid[0][4].item<bool>());  // lands outside image 1
}

}  // namespace
}  // namespace eto::data
