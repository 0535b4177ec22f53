#include "eto/testing/scene.h"

#include <fmt/format.h>

#include <fmt/ranges.h>

#include <opencv2/hdf.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <vector>

#include "eto/data/colmap_model.h"
#include "eto/image/synthetic.h"
#include "eto/util/fs.h"

namespace eto::testing {

namespace {
constexpr int kW = kSceneWidth, kH = kSceneHeight;
const cv::Matx33d kK(150, 0, 79.5, 0, 150, 63.5, 0, 0, 1);

// The colour and depth (mm) a camera sees, texture coordinates from the world point.
cv::Mat RenderView(const cv::Matx44d& pose, const cv::Matx33d& K, cv::Size size,
                   const cv::Mat& texture, cv::Mat* depth_mm = nullptr) {
  cv::Mat mapx(size, CV_32F), mapy(size, CV_32F), depth(size, CV_16U);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const SceneHit h = CastRay(pose, x, y, K);
      mapx.at<float>(y, x) = static_cast<float>((h.X[0] + 3) * 80 + (h.X[2] < 4 ? 40 : 0));
      mapy.at<float>(y, x) = static_cast<float>((h.X[1] + 3) * 80);
      depth.at<uint16_t>(y, x) = static_cast<uint16_t>(std::lround(h.depth * 1000));
    }
  cv::Mat colour;
  cv::remap(texture, colour, mapx, mapy, cv::INTER_LINEAR);
  if (depth_mm) *depth_mm = depth;
  return colour;
}

void WritePose(const std::string& path, const cv::Matx44d& pose) {
  std::string text;
  for (int r = 0; r < 4; ++r)
    text += fmt::format("{} {} {} {}\n", pose(r, 0), pose(r, 1), pose(r, 2), pose(r, 3));
  WriteFileAtomic(path, text);
}

void Render(const std::string& dir, const std::string& frame, const cv::Matx44d& pose,
            const cv::Mat& texture, SceneLayout layout) {
  cv::Mat depth;
  const cv::Mat colour = RenderView(pose, kK, {kW, kH}, texture, &depth);
  if (layout == SceneLayout::kColmap) {
    cv::imwrite(dir + "/images/" + frame + ".png", colour);
    return;
  }
  if (layout == SceneLayout::kScanNet) {
    cv::imwrite(dir + "/color/" + frame + ".png", colour);
    cv::imwrite(dir + "/depth/" + frame + ".png", depth);
    WritePose(dir + "/pose/" + frame + ".txt", pose);
    return;
  }
  cv::imwrite(dir + "/dense0/imgs/" + frame + ".png", colour);
  cv::Mat metres;
  depth.convertTo(metres, CV_32F, 1.0 / 1000.0);  // as the ScanNet loader converts millimetres
  const cv::Ptr<cv::hdf::HDF5> h5 = cv::hdf::open(dir + "/dense0/depths/" + frame + ".h5");
  h5->dscreate(metres.rows, metres.cols, CV_32F, "depth");
  h5->dswrite(metres, "depth");
  h5->close();
}
// The COLMAP model of the two views: cameras, poses and the points under a grid of view 0.
void WriteColmapModel(const std::string& dir, const cv::Matx44d& pose1) {
  ColmapModel model;
  ColmapCamera camera;
  camera.id = 1;
  camera.model = "PINHOLE";
  camera.width = kW;
  camera.height = kH;
  camera.params = {kK(0, 0), kK(1, 1), kK(0, 2), kK(1, 2)};
  model.cameras[1] = camera;
  const cv::Matx44d world_to[2] = {cv::Matx44d::eye(), pose1.inv()};
  for (int k = 0; k < 2; ++k) {
    ColmapImage image;
    image.id = k + 1;
    image.camera_id = 1;
    image.name = k == 0 ? "0.png" : "10.png";
    const cv::Matx44d& T = world_to[k];
    image.q = RotationToQuaternion(cv::Matx33d(T(0, 0), T(0, 1), T(0, 2), T(1, 0), T(1, 1), T(1, 2),
                                               T(2, 0), T(2, 1), T(2, 2)));
    image.t = {T(0, 3), T(1, 3), T(2, 3)};
    model.images[k + 1] = image;
  }
  int64_t next = 1;
  for (int y = 3; y < kH; y += 6) {
    for (int x = 3; x < kW; x += 6) {
      const SceneHit hit = CastRay(cv::Matx44d::eye(), x, y);
      ColmapPoint3D point;
      point.id = next++;
      point.xyz = hit.X;
      const auto observe = [&](int k, cv::Point2d p) {
        ColmapImage& image = model.images[k + 1];
        point.track.push_back({k + 1, static_cast<int>(image.points2d.size())});
        image.points2d.push_back(p);
        image.point3d_ids.push_back(point.id);
      };
      observe(0, {static_cast<double>(x), static_cast<double>(y)});
      const cv::Vec4d X1 = world_to[1] * cv::Vec4d(hit.X[0], hit.X[1], hit.X[2], 1);
      const cv::Vec3d p1 = kK * cv::Vec3d(X1[0], X1[1], X1[2]);
      const double u = p1[0] / p1[2], v = p1[1] / p1[2];
      if (u >= 0 && u <= kW - 1 && v >= 0 && v <= kH - 1 &&
          std::abs(CastRay(pose1, u, v).depth - X1[2]) < 1e-6 * X1[2])
        observe(1, {u, v});
      model.points[point.id] = point;
    }
  }
  WriteColmapModelText(model, dir + "/sparse");
}
}  // namespace

cv::Matx33d SceneIntrinsics() { return kK; }

SceneHit CastRay(const cv::Matx44d& P, double u, double v, const cv::Matx33d& K) {
  const cv::Matx33d R(P(0, 0), P(0, 1), P(0, 2), P(1, 0), P(1, 1), P(1, 2), P(2, 0), P(2, 1),
                      P(2, 2));
  const cv::Vec3d c(P(0, 3), P(1, 3), P(2, 3));
  const cv::Vec3d d = R * (K.inv() * cv::Vec3d(u, v, 1));  // camera ray with z = 1
  SceneHit best{1e9, {}};
  for (double zp : {3.0, 6.0}) {
    const double s = (zp - c[2]) / d[2];
    if (s <= 0) continue;
    const cv::Vec3d X = c + s * d;
    if (zp == 3.0 && (std::abs(X[0]) >= 0.5 || std::abs(X[1]) >= 0.5)) continue;
    if (s < best.depth) best = {s, X};  // s is the camera-frame z since the ray has z = 1
  }
  return best;
}

cv::Matx44d WriteTwoViewScene(const std::string& root, const std::string& scene,
                              SceneLayout layout) {
  const std::string dir = root + "/" + scene;
  const bool scannet = layout == SceneLayout::kScanNet;
  for (const char* sub : scannet ? std::vector<const char*>{"color", "depth", "pose", "intrinsic"}
                         : layout == SceneLayout::kColmap
                             ? std::vector<const char*>{"images", "sparse"}
                             : std::vector<const char*>{"dense0/imgs", "dense0/depths"})
    std::filesystem::create_directories(dir + "/" + sub);
  const cv::Mat texture = MakeTexturedImage({600, 500}, 5);
  const double a = 0.12;  // camera 1: moved right, turned back towards the scene
  const cv::Matx44d pose1(std::cos(a), 0, -std::sin(a), 0.9, 0, 1, 0, 0.05, std::sin(a), 0,
                          std::cos(a), 0.1, 0, 0, 0, 1);
  Render(dir, "0", cv::Matx44d::eye(), texture, layout);
  Render(dir, "10", pose1, texture, layout);
  if (layout == SceneLayout::kColmap) {
    WriteColmapModel(dir, pose1);
    WriteFileAtomic(root + "/pairs.txt", "# scene image0 image1\n" + scene + " 0.png 10.png\n");
    return pose1;
  }
  if (scannet) {
    WriteFileAtomic(dir + "/intrinsic/intrinsic_color.txt",
                    fmt::format("{} 0 {} 0\n0 {} {} 0\n0 0 1 0\n0 0 0 1\n", kK(0, 0), kK(0, 2),
                                kK(1, 1), kK(1, 2)));
    WriteFileAtomic(root + "/pairs.txt", "# scene frame0 frame1\n" + scene + " 0 10\n");
    return pose1;
  }
  // Camera 0 is the world frame: T_0to1 = pose1^-1.
  const cv::Matx44d T = pose1.inv();
  WriteFileAtomic(
      root + "/pairs.txt",
      fmt::format("{0}/dense0/imgs/0.png {0}/dense0/imgs/10.png 0 0 {1:.17g} {1:.17g} "
                  "{2:.17g}\n",
                  scene, fmt::join(kK.val, kK.val + 9, " "), fmt::join(T.val, T.val + 16, " ")));
  return pose1;
}

void WriteMultiViewScene(const std::string& dir, int views, int width, int height) {
  std::filesystem::create_directories(dir);
  const double f = 1.1 * width;
  const cv::Matx33d K(f, 0, (width - 1) / 2.0, 0, f, (height - 1) / 2.0, 0, 0, 1);
  const cv::Mat texture = MakeTexturedImage({1200, 1000}, 11);
  for (int i = 0; i < views; ++i) {
    // Along x from -0.8 to 0.8, each camera turned to look at the wall's centre.
    const double x = views > 1 ? -0.8 + 1.6 * i / (views - 1) : 0.0;
    const double a = std::atan2(-x, 6.0);
    const cv::Matx44d pose(std::cos(a), 0, std::sin(a), x, 0, 1, 0, 0.03 * i, -std::sin(a), 0,
                           std::cos(a), 0, 0, 0, 0, 1);
    cv::imwrite(fmt::format("{}/view_{:02d}.png", dir, i),
                RenderView(pose, K, {width, height}, texture));
  }
}

}  // namespace eto::testing
