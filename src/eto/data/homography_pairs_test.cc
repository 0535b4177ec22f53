#include "eto/data/homography_pairs.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <Eigen/SVD>

#include <opencv2/imgcodecs.hpp>

#include <optional>

#include "eto/data/ground_truth.h"
#include "eto/geometry/homography_tensor.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto::data {
namespace {

// A folder of generated "photos".
std::string PhotoFolder(int n = 6) {
  const std::string dir = testing::ScratchDir();
  for (int i = 0; i < n; ++i)
    cv::imwrite(dir + "/p" + std::to_string(i) + ".png",
                testing::MakeTexturedImage({200, 160}, 40 + i));
  return dir;
}

// Mean |image1(q) - image0(p)| (nearest pixels) over a grid of points p of pair k whose target
// q = gt(p) is valid and away from the border; only points in (or out of) the foreground when
// `foreground` is set. Returns the mean and the number of points.
std::pair<double, int> LookupDifference(const PairBatch& a, int k, const GroundTruth& gt, int w,
                                        int h, std::optional<bool> foreground) {
  std::vector<float> pts;
  for (int y = 4; y < h; y += 4)
    for (int x = 4; x < w; x += 4) pts.insert(pts.end(), {float(x), float(y)});
  const auto p = torch::from_blob(pts.data(), {1, (long)pts.size() / 2, 2}, torch::kFloat).clone();
  const auto B = a.H.size(0);
  const auto [q, valid] = gt.Map(p.expand({B, p.size(1), 2}).contiguous());
  double diff = 0;
  int n = 0;
  for (int64_t i = 0; i < p.size(1); ++i) {
    const int x = static_cast<int>(pts[2 * i]), y = static_cast<int>(pts[2 * i + 1]);
    if (!valid[k][i].item<bool>()) continue;
    if (foreground && (a.mask0[k][y][x].item<float>() > 0.5f) != *foreground) continue;
    const int u = static_cast<int>(std::lround(q[k][i][0].item<double>()));
    const int v = static_cast<int>(std::lround(q[k][i][1].item<double>()));
    if (u < 2 || v < 2 || u >= w - 2 || v >= h - 2) continue;
    diff += (a.image1[k].select(1, v).select(1, u) - a.image0[k].select(1, y).select(1, x))
                .abs()
                .mean()
                .item<double>();
    ++n;
  }
  return {n ? diff / n : 0.0, n};
}

TEST(RandomHomography, DeterministicAndRespectsOverlap) {
  HomographySamplerOptions o;
  o.min_overlap = 0.5;
  for (uint64_t seed = 0; seed < 30; ++seed) {
    const Eigen::Matrix3d H = RandomHomography(256, 192, o, seed);
    EXPECT_EQ((H - RandomHomography(256, 192, o, seed)).norm(), 0.0);
    EXPECT_GE(Overlap(H, 256, 192), 0.5) << seed;
  }
  EXPECT_NE((RandomHomography(256, 192, o, 1) - RandomHomography(256, 192, o, 2)).norm(), 0.0);
  o.scale_min = 0;
  EXPECT_THROW(o.Check(), InvalidInput);
}

TEST(RandomHomography, OverlapEitherDrawsZoomedOutImage1) {
  // Image 1 zoomed out ~2.5x: it shows all of image 0 in ~16 % of its area.
  HomographySamplerOptions o;
  o.scale_min = 0.38;
  o.scale_max = 0.42;
  o.translation = 0.1;
  o.perspective = 0;
  for (uint64_t seed = 0; seed < 10; ++seed) {
    // The fraction-of-image-1 rule never accepts such a draw: every try fails -> identity.
    EXPECT_TRUE(RandomHomography(256, 192, o, seed).isIdentity()) << seed;
  }
  o.overlap_either = true;
  for (uint64_t seed = 0; seed < 10; ++seed) {
    const Eigen::Matrix3d H = RandomHomography(256, 192, o, seed);
    EXPECT_FALSE(H.isIdentity()) << seed;
    const double zoom = std::sqrt(std::abs(H.topLeftCorner<2, 2>().determinant()));
    EXPECT_NEAR(zoom, 0.4, 0.021) << seed;
    EXPECT_LT(Overlap(H, 256, 192), 0.4) << seed;
    EXPECT_GE(Overlap(H.inverse(), 256, 192), o.min_overlap) << seed;
  }
}

TEST(RandomHomography, TiltForeshortensAlongARandomDirectionEitherWay) {
  HomographySamplerOptions o;
  o.scale_min = o.scale_max = 1.0;
  o.rotation_deg = 0;
  o.perspective = 0;
  o.translation = 0;
  o.min_overlap = 0.2;
  o.overlap_either = true;
  const Eigen::Matrix3d plain = RandomHomography(256, 192, o, 3);
  EXPECT_TRUE(plain.isIdentity(1e-12));  // nothing to draw: the identity
  o.tilt_max = 4;
  int shrink = 0, stretch = 0, strong = 0;
  for (uint64_t seed = 0; seed < 40; ++seed) {
    const Eigen::Matrix3d H = RandomHomography(256, 192, o, seed);
    EXPECT_EQ((H - RandomHomography(256, 192, o, seed)).norm(), 0.0);
    EXPECT_NEAR(H(2, 0), 0, 1e-12);  // affine
    // Singular values: 1 across the direction, f along it (f = 1 / t or t).
    const Eigen::Vector2d sv =
        Eigen::JacobiSVD<Eigen::Matrix2d>(H.topLeftCorner<2, 2>()).singularValues();
    const bool one_first = std::abs(sv[0] - 1) < 1e-9, one_second = std::abs(sv[1] - 1) < 1e-9;
    ASSERT_TRUE(one_first || one_second) << seed << ": " << sv.transpose();
    const double f = one_first ? sv[1] : sv[0];
    EXPECT_GE(std::max(f, 1 / f), 1 - 1e-9);
    EXPECT_LE(std::max(f, 1 / f), 4 + 1e-9);
    shrink += f < 1;
    stretch += f > 1;
    strong += std::max(f, 1 / f) > 2.5;
  }
  EXPECT_GT(shrink, 5);
  EXPECT_GT(stretch, 5);
  EXPECT_GT(strong, 5);
  o.tilt_max = 0.5;
  EXPECT_THROW(o.Check(), InvalidInput);
}

TEST(MakePairs, DeterministicAndImage1IsImage0SeenThroughH) {
  const PhotoCollection photos(PhotoFolder(), 3, 160, 3);
  EXPECT_EQ(photos.train_size() + photos.validation_size(), 6u);
  EXPECT_EQ(photos.validation_size(), 2u);  // every 3rd photo
  PairOptions o;
  o.width = 128;
  o.height = 96;
  o.photometric = PhotometricOptions{0, 0, 0, 0, 0, 0.3};  // no photometric change
  const PairBatch a = MakePairs(photos, false, {0, 1, 2}, 7, o);
  const PairBatch b = MakePairs(photos, false, {0, 1, 2}, 7, o);
  EXPECT_TRUE(torch::equal(a.image1, b.image1));
  EXPECT_TRUE(torch::equal(a.H, b.H));
  EXPECT_EQ(a.image0.sizes(), (torch::IntArrayRef{3, 3, 96, 128}));
  const PairBatch c = MakePairs(photos, false, {3}, 7, o);
  EXPECT_FALSE(torch::equal(c.image0[0], a.image0[0]));
  // image1(H x) == image0(x) where H x lands inside image 1.
  const HomographyGroundTruth gt(a.H, {96, 128});
  for (int k = 0; k < 3; ++k) {
    const auto [diff, n] = LookupDifference(a, k, gt, 128, 96, {});
    ASSERT_GT(n, 20) << k;
    EXPECT_LT(diff, 0.08) << k;  // nearest-pixel lookup on a textured image
  }
}

// A foreground layer: its own motion, antialiased coverage in both images, its texture seen
// through H_fg, the background's through H, occluded background points invalid.
TEST(MakePairs, ForegroundLayerMovesByItsOwnHomography) {
  const PhotoCollection photos(PhotoFolder(), 3, 160, 3);
  PairOptions o;
  o.width = 128;
  o.height = 96;
  o.photometric = PhotometricOptions{0, 0, 0, 0, 0, 0.3};
  const PairBatch plain = MakePairs(photos, false, {0, 1, 2}, 7, o);
  EXPECT_FALSE(plain.mask0.defined());
  o.foreground.probability = 1.0;
  o.foreground.size_min = 0.25;
  const PairBatch a = MakePairs(photos, false, {0, 1, 2}, 7, o);
  EXPECT_TRUE(torch::equal(a.mask1, MakePairs(photos, false, {0, 1, 2}, 7, o).mask1));
  EXPECT_TRUE(torch::equal(a.H, plain.H));  // the background's motion is the same draw
  ASSERT_EQ(a.mask0.sizes(), (torch::IntArrayRef{3, 96, 128}));
  const LayeredGroundTruth gt(a.H, a.H_fg, a.mask0, a.mask1);
  for (int k = 0; k < 3; ++k) {
    EXPECT_GT((a.H_fg[k] - a.H[k]).abs().max().item<float>(), 1e-3) << k;
    EXPECT_GT((a.mask0[k] > 0.99).sum().item<int64_t>(), 200) << k;
    EXPECT_GT((a.mask0[k] < 0.01).sum().item<int64_t>(), 200) << k;
    for (const bool foreground : {true, false}) {
      const auto [diff, n] = LookupDifference(a, k, gt, 128, 96, foreground);
      ASSERT_GT(n, 5) << k << foreground;
      EXPECT_LT(diff, 0.08) << k << foreground;
    }
  }
  // A single-homography map puts the foreground's points in the wrong place.
  const HomographyGroundTruth wrong(a.H, {96, 128});
  double worst = 0;
  for (int k = 0; k < 3; ++k)
    worst = std::max(worst, LookupDifference(a, k, wrong, 128, 96, true).first);
  EXPECT_GT(worst, 0.08);
  o.foreground.scale = 0.5;
  EXPECT_THROW(o.Check(), InvalidInput);
}

// The photo pack (the GPU build's data source) holds exactly the folder's photos and split.
TEST(PhotoCollection, PackRoundTripAndErrors) {
  const std::string dir = PhotoFolder(5);
  const PhotoCollection folder(dir, 3, 120, 2);
  const std::string pack = testing::ScratchDir() + "/photos.etop";
  folder.SavePack(pack);
  const PhotoCollection packed(pack, 3, 0);
  ASSERT_EQ(packed.train_size(), folder.train_size());
  ASSERT_EQ(packed.validation_size(), folder.validation_size());
  for (size_t i = 0; i < folder.train_size(); ++i)
    EXPECT_TRUE(torch::equal(packed.train(i), folder.train(i)));
  EXPECT_EQ(packed.validation(0).size(1), 120);  // shorter side cached at 120
  PairOptions o;
  o.width = o.height = 64;
  EXPECT_TRUE(torch::equal(MakePairs(packed, false, {0, 1}, 5, o).image1,
                           MakePairs(folder, false, {0, 1}, 5, o).image1));
  EXPECT_THROW(PhotoCollection(pack, 1, 0), InvalidInput);  // 3-channel photos
  std::string bytes = ReadFile(pack, "pack");
  WriteFileAtomic(pack, bytes.substr(0, bytes.size() - 10));
  EXPECT_THROW(PhotoCollection(pack, 3, 0), InvalidInput);
  WriteFileAtomic(pack, "ETOPHOTO garbage");
  EXPECT_THROW(PhotoCollection(pack, 3, 0), InvalidInput);
}

TEST(MakePairs, PhotometricAugmentationStaysInRange) {
  const PhotoCollection photos(PhotoFolder(3), 1, 160, 2);
  PairOptions o;
  o.width = 64;
  o.height = 64;
  o.in_channels = 1;
  o.photometric.blur_prob = 1.0;
  const PairBatch a = MakePairs(photos, true, {0, 1}, 3, o);
  EXPECT_EQ(a.image0.size(1), 1);
  EXPECT_GE(a.image0.min().item<float>(), 0.f);
  EXPECT_LE(a.image1.max().item<float>(), 1.f);
  EXPECT_THROW(PhotoCollection(testing::ScratchDir(), 3, 160), InvalidInput);  // empty folder
}

}  // namespace
}  // namespace eto::data
