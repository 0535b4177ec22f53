#include "eto/data/colmap_model.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>

#include <cstring>
#include <filesystem>
#include <random>

#include "eto/testing/cli_run.h"
#include "eto/testing/mutate.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto {
namespace {

namespace fs = std::filesystem;

cv::Matx33d Rodrigues(const cv::Vec3d& r) {
  cv::Matx33d R;
  cv::Rodrigues(r, R);
  return R;
}

// A generated model: three cameras, five images around a cloud of points, every point
// projected into each image it falls in (eto's pixels), tracks both ways.
ColmapModel MakeModel(uint32_t seed = 3) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  ColmapModel m;
  m.cameras[1] = {1, "PINHOLE", 640, 480, {500, 510, 319.5, 239.25}};
  m.cameras[2] = {2, "SIMPLE_RADIAL", 800, 600, {700, 400.1, 299.7, 0.0}};
  m.cameras[3] = {3, "OPENCV", 640, 427, {480, 470, 320, 213, -0.1, 0.01, 0.001, 0}};
  for (int i = 1; i <= 5; ++i) {
    ColmapImage im;
    im.id = 10 + i;
    im.camera_id = 1 + i % 3;
    im.name = fmt::format("sub/img{}.jpg", i);  // in a folder
    const cv::Matx33d R = Rodrigues({0.2 * u(rng), 0.3 * i / 5.0, 0.1 * u(rng)});
    im.q = RotationToQuaternion(R);
    im.t = cv::Vec3d(-0.5 * i, 0.1 * u(rng), 0.2 * u(rng));
    m.images[im.id] = im;
  }
  for (int64_t p = 0; p < 60; ++p) {
    ColmapPoint3D pt;
    pt.id = 1000 + p * 7;
    pt.xyz = cv::Vec3d(2 * u(rng), 1.5 * u(rng), 6 + 2 * u(rng));
    pt.rgb = cv::Vec3b(static_cast<uchar>(p), 128, static_cast<uchar>(255 - p));
    pt.error = 0.25 + 0.01 * p;
    for (auto& [id, im] : m.images) {
      const cv::Vec3d X = im.R() * pt.xyz + im.t;
      const cv::Vec3d x = m.cameras.at(im.camera_id).K() * X;
      const cv::Point2d q(x[0] / x[2], x[1] / x[2]);
      const auto& c = m.cameras.at(im.camera_id);
      if (X[2] <= 0 || q.x < 0 || q.y < 0 || q.x > c.width - 1 || q.y > c.height - 1) continue;
      pt.track.emplace_back(id, static_cast<int>(im.points2d.size()));
      im.points2d.push_back(q);
      im.point3d_ids.push_back(pt.id);
    }
    if (pt.track.size() >= 2) m.points[pt.id] = pt;
  }
  // Tracks that name points that were dropped: mark those observations as without a point.
  for (auto& [id, im] : m.images)
    for (auto& p : im.point3d_ids)
      if (!m.points.count(p)) p = -1;
  return m;
}

void ExpectEqual(const ColmapModel& a, const ColmapModel& b, double tol = 1e-9) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (const auto& [id, c] : a.cameras) {
    const auto& d = b.cameras.at(id);
    EXPECT_EQ(c.model, d.model);
    EXPECT_EQ(c.width, d.width);
    EXPECT_EQ(c.height, d.height);
    ASSERT_EQ(c.params.size(), d.params.size());
    for (size_t i = 0; i < c.params.size(); ++i) EXPECT_NEAR(c.params[i], d.params[i], tol);
  }
  ASSERT_EQ(a.images.size(), b.images.size());
  for (const auto& [id, im] : a.images) {
    const auto& jm = b.images.at(id);
    EXPECT_EQ(im.name, jm.name);
    EXPECT_EQ(im.camera_id, jm.camera_id);
    EXPECT_LT(cv::norm(im.q - jm.q), tol);
    EXPECT_LT(cv::norm(im.t - jm.t), tol);
    ASSERT_EQ(im.points2d.size(), jm.points2d.size());
    for (size_t i = 0; i < im.points2d.size(); ++i) {
      EXPECT_LT(cv::norm(im.points2d[i] - jm.points2d[i]), tol);
      EXPECT_EQ(im.point3d_ids[i], jm.point3d_ids[i]);
    }
  }
  ASSERT_EQ(a.points.size(), b.points.size());
  for (const auto& [id, p] : a.points) {
    const auto& q = b.points.at(id);
    EXPECT_LT(cv::norm(p.xyz - q.xyz), tol);
    EXPECT_EQ(p.rgb, q.rgb);
    EXPECT_NEAR(p.error, q.error, tol);
    EXPECT_EQ(p.track, q.track);
  }
}

TEST(ColmapModel, QuaternionsRoundTrip) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-3.14, 3.14);
  for (int i = 0; i < 200; ++i) {
    const cv::Matx33d R = Rodrigues({u(rng), u(rng) / 2, u(rng) / 3});
    EXPECT_LT(cv::norm(QuaternionToRotation(RotationToQuaternion(R)) - R), 1e-12);
  }
  // Half turns (trace -1) and the identity.
  for (const cv::Vec3d axis : {cv::Vec3d(CV_PI, 0, 0), cv::Vec3d(0, CV_PI, 0),
                               cv::Vec3d(0, 0, CV_PI), cv::Vec3d(0, 0, 0)}) {
    const cv::Matx33d R = Rodrigues(axis);
    EXPECT_LT(cv::norm(QuaternionToRotation(RotationToQuaternion(R)) - R), 1e-12);
  }
  EXPECT_LT(cv::norm(RotationToQuaternion(cv::Matx33d::eye()) - cv::Vec4d(1, 0, 0, 0)), 1e-15);
}

TEST(ColmapModel, TextRoundTripAndPixelConvention) {
  const std::string dir = testing::ScratchDir();
  const ColmapModel m = MakeModel();
  ASSERT_GE(m.points.size(), 20u);
  WriteColmapModelText(m, dir + "/sparse");
  ExpectEqual(m, ReadColmapModel(dir + "/sparse"));
  // The files hold COLMAP's convention: a principal point 0.5 px further.
  const std::string cameras = ReadFile(dir + "/sparse/cameras.txt", "cameras");
  EXPECT_NE(cameras.find("1 PINHOLE 640 480 500 510 320 239.75"), std::string::npos) << cameras;
  // Read as a model in eto's convention (pixel centre 0), everything moves by +0.5.
  const ColmapModel shifted = ReadColmapModel(dir + "/sparse", 0.0);
  EXPECT_DOUBLE_EQ(shifted.cameras.at(1).K()(0, 2), 320.0);
  const auto& im = m.images.begin()->second;
  EXPECT_NEAR(shifted.images.at(im.id).points2d[0].x, im.points2d[0].x + 0.5, 1e-9);
  EXPECT_TRUE(m.cameras.at(3).Distorted());
  EXPECT_FALSE(m.cameras.at(2).Distorted());  // SIMPLE_RADIAL with k = 0
  EXPECT_EQ(ColmapModelParams("OPENCV"), 8);
  EXPECT_EQ(ColmapModelParams("NOPE"), std::nullopt);
  ColmapModel spaced = m;
  spaced.images.begin()->second.name = "a b.jpg";
  EXPECT_THROW(WriteColmapModelText(spaced, dir + "/spaced"), InvalidInput);
}

// COLMAP itself converts our text to its binary format, which we read back unchanged.
TEST(ColmapModel, BinaryAsColmapWritesIt) {
  ASSERT_EQ(testing::RunShell("command -v colmap").status, 0)
      << "colmap is not installed: run scripts/setup.sh --tests (as root)";
  const std::string dir = testing::ScratchDir();
  const ColmapModel m = MakeModel(5);
  WriteColmapModelText(m, dir + "/text");
  fs::create_directories(dir + "/bin");
  const auto r = testing::RunShell(fmt::format(
      "QT_QPA_PLATFORM=offscreen colmap model_converter --input_path {0}/text --output_path "
      "{0}/bin --output_type BIN",
      dir));
  ASSERT_EQ(r.status, 0) << r.output;
  ASSERT_TRUE(fs::exists(dir + "/bin/images.bin"));
  ExpectEqual(m, ReadColmapModel(dir + "/bin"), 1e-9);

  // Every truncation and thousands of mutations of the binary files: read or refused with
  // InvalidInput, never a crash or a huge allocation.
  std::mt19937 rng(9);
  for (const char* file : {"cameras.bin", "images.bin", "points3D.bin"}) {
    const std::string path = dir + "/bin/" + file;
    const std::string good = ReadFile(path, "bin");
    for (size_t cut = 0; cut < good.size(); cut += std::max<size_t>(1, good.size() / 97)) {
      WriteFileAtomic(path, good.substr(0, cut));
      EXPECT_THROW(ReadColmapModel(dir + "/bin"), InvalidInput) << file << " cut at " << cut;
    }
    for (int i = 0; i < 300; ++i) {
      WriteFileAtomic(path, testing::Mutate(good, rng, 64));
      try {
        ReadColmapModel(dir + "/bin");
      } catch (const InvalidInput&) {
      }
    }
    WriteFileAtomic(path, good);
  }
}

TEST(ColmapModel, BadTextIsRefusedWithFileAndLine) {
  const std::string dir = testing::ScratchDir();
  WriteColmapModelText(MakeModel(), dir);
  const std::string cameras = ReadFile(dir + "/cameras.txt", "cameras");
  const std::string images = ReadFile(dir + "/images.txt", "images");
  const auto refused = [&](const std::string& file, const std::string& text,
                           const std::string& message) {
    WriteFileAtomic(dir + "/" + file, text);
    try {
      ReadColmapModel(dir);
      ADD_FAILURE() << "accepted: " << text.substr(0, 120);
    } catch (const InvalidInput& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
    }
  };
  refused("cameras.txt", "1 PINHOLE 640 480 500 500 320\n",
          "cameras.txt:1: camera model PINHOLE has 4");
  refused("cameras.txt", "1 FISHY 640 480 500\n", "unknown camera model 'FISHY'");
  refused("cameras.txt", "# x\n1 PINHOLE 640 480 500 500 320 nan\n", "cameras.txt:2: token 8");
  refused("cameras.txt", "1 PINHOLE 0 480 500 500 320 240\n", "size must be positive");
  WriteFileAtomic(dir + "/cameras.txt", cameras);
  refused("images.txt", "1 1 0 0 0 0 0 0 99 a.jpg\n\n", "names camera 99");
  refused("images.txt", "1 1 0 0 0 0 0 0 1 a.jpg\n1 2\n",
          "images.txt:2: expected 'X Y POINT3D_ID'");
  refused("images.txt", "1 0 0 0 0 0 0 0 1 a.jpg\n\n", "quaternion is zero");
  WriteFileAtomic(dir + "/images.txt", images);
  refused("points3D.txt", "1 0 0 1 0 0 0 0.5 12345 0\n", "point 1 is seen in image 12345");
  refused("points3D.txt", "1 0 0 1 300 0 0 0.5\n", "colour 300");
  fs::remove(dir + "/points3D.txt");
  EXPECT_EQ(ReadColmapModel(dir).points.size(), 0u);  // points3D is optional
  fs::remove(dir + "/cameras.txt");
  refused("x.txt", "", "neither cameras.txt nor cameras.bin");
  EXPECT_THROW(ReadColmapModel(dir + "/missing"), InvalidInput);
}

// The ground-truth pose of two images maps every 3D point seen in both from camera 0 to camera
// 1, and K projects it where the model saw it.
TEST(ColmapModel, PosePairsMapThePointsBetweenTheCameras) {
  ColmapModel m = MakeModel();
  m.cameras.at(3).params[4] = 0;  // undistorted, so that every camera is pinhole
  m.cameras.at(3).params[5] = 0;
  m.cameras.at(3).params[6] = 0;
  int checked = 0;
  for (const auto& [id0, a] : m.images)
    for (const auto& [id1, b] : m.images) {
      if (id0 == id1) continue;
      const auto pairs = PosePairsFromModel(m, {{a.name, b.name}}, "/data/images");
      ASSERT_EQ(pairs.size(), 1u);
      const PosePair& p = pairs[0];
      EXPECT_EQ(p.image0, "/data/images/" + a.name);
      for (size_t i = 0; i < b.points2d.size(); ++i) {
        if (b.point3d_ids[i] < 0) continue;
        const cv::Vec3d X = m.points.at(b.point3d_ids[i]).xyz;
        const cv::Vec3d X0 = a.R() * X + a.t;
        const cv::Vec3d x1 = p.K1 * (p.R * X0 + p.t);
        EXPECT_LT(cv::norm(cv::Point2d(x1[0] / x1[2], x1[1] / x1[2]) - b.points2d[i]), 1e-7);
        ++checked;
      }
    }
  EXPECT_GT(checked, 100);
  const ColmapModel distorted = MakeModel();
  const auto& im3 = *std::find_if(distorted.images.begin(), distorted.images.end(),
                                  [](const auto& e) { return e.second.camera_id == 3; });
  try {
    PosePairsFromModel(distorted, {{distorted.images.begin()->second.name, im3.second.name}}, ".");
    ADD_FAILURE() << "a distorted camera was accepted";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("image_undistorter"), std::string::npos) << e.what();
  }
  EXPECT_THROW(PosePairsFromModel(m, {{"nope.jpg", m.images.begin()->second.name}}, "."),
               InvalidInput);
}

}  // namespace
}  // namespace eto
