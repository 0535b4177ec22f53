// A generated 3D scene for depth + pose tests: a textured wall (z = 6) and a nearer square
// occluder (z = 3, |x|, |y| < 0.5) rendered from cameras with known poses, written in
// ScanNet's export layout or MegaDepth's (see eto/data/depth_pairs.h).
#pragma once

#include <opencv2/core.hpp>

#include <string>

namespace eto::testing {

constexpr int kSceneWidth = 160, kSceneHeight = 128;
// The intrinsics of every rendered view.
cv::Matx33d SceneIntrinsics();

struct SceneHit {
  double depth;  // camera-frame z of the first surface hit
  cv::Vec3d X;   // world point
};
// Casts the ray through pixel (u, v) of a camera with pose cam_to_world and intrinsics K.
SceneHit CastRay(const cv::Matx44d& cam_to_world, double u, double v,
                 const cv::Matx33d& K = SceneIntrinsics());

enum class SceneLayout { kScanNet, kMegaDepth, kColmap };
// Writes two views (frames "0" and "10") and ROOT/pairs.txt listing the pair. ScanNet:
// ROOT/<scene>/{color,depth,pose,intrinsic}; MegaDepth: ROOT/<scene>/dense0/{imgs,depths}
// with a 38-token pair line (the same depths, in metres); COLMAP: ROOT/<scene>/images/{0,10}.png
// and a text model ROOT/<scene>/sparse whose 3D points are the surface points under a 6-px
// grid of view 0 (tracked in view 1 where it sees them, else in view 0 alone), as
// scripts/posed-gt.py writes real scenes. Returns pose1 (pose0 is the identity).
cv::Matx44d WriteTwoViewScene(const std::string& root, const std::string& scene,
                              SceneLayout layout = SceneLayout::kScanNet);

// Writes `views` photographs of the same scene (width x height, focal 1.1 * width) from
// cameras spread along a horizontal arc facing it, as DIR/view_00.png, view_01.png, ...
// For structure-from-motion tests.
void WriteMultiViewScene(const std::string& dir, int views, int width = 480, int height = 360);

}  // namespace eto::testing
