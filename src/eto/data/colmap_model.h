// COLMAP sparse models (cameras, images with their poses, 3D points), in COLMAP's text
// (cameras.txt, images.txt, points3D.txt) or binary (*.bin) format, and the ground-truth pose
// pairs they give.
//
// Pixels: COLMAP puts the centre of the top-left pixel at (0.5, 0.5), eto at (0, 0). The
// readers take the model's convention (`pixel_centre`, COLMAP's by default) and return eto's:
// principal points and 2D points shifted by -pixel_centre. Some datasets store eto's
// convention in COLMAP files (pixel_centre 0). The writer takes eto's and writes COLMAP's.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "eto/data/pairs.h"

namespace eto {

struct ColmapCamera {
  int id = 0;
  std::string model;  // SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, ...
  int width = 0, height = 0;
  std::vector<double> params;  // COLMAP's order for the model, principal point in eto's pixels
  // fx, fy, cx, cy of the model's parameters.
  cv::Matx33d K() const;
  // Whether the model has distortion terms that are not zero.
  bool Distorted() const;
};

struct ColmapImage {
  int id = 0;
  cv::Vec4d q{1, 0, 0, 0};  // world-to-camera rotation, (qw, qx, qy, qz), Hamilton
  cv::Vec3d t{0, 0, 0};     // X_cam = R(q) X_world + t
  int camera_id = 0;
  std::string name;                   // relative to the model's image folder
  std::vector<cv::Point2d> points2d;  // eto's pixels
  std::vector<int64_t> point3d_ids;   // -1: no 3D point
  cv::Matx33d R() const;
};

struct ColmapPoint3D {
  int64_t id = 0;
  cv::Vec3d xyz;
  cv::Vec3b rgb;
  double error = 0;                        // mean reprojection error (px)
  std::vector<std::pair<int, int>> track;  // (image id, index into its points2d)
};

struct ColmapModel {
  std::map<int, ColmapCamera> cameras;
  std::map<int, ColmapImage> images;
  std::map<int64_t, ColmapPoint3D> points;
  // The image of a name, or nullptr.
  const ColmapImage* FindImage(const std::string& name) const;
  // Throws InvalidInput when an image names a missing camera or a track a missing image or
  // point index.
  void Check(const std::string& where) const;
};

// The number of parameters of a COLMAP camera model, or nullopt for an unknown model.
std::optional<int> ColmapModelParams(const std::string& model);

// Reads `folder`/cameras, images, points3D (.txt, else .bin; points3D may be missing).
// Throws InvalidInput naming the file and line (text) or byte offset (binary) on bad input.
ColmapModel ReadColmapModel(const std::string& folder, double pixel_centre = 0.5);

// Writes cameras.txt, images.txt, points3D.txt into `folder` in COLMAP's pixel convention.
void WriteColmapModelText(const ColmapModel& model, const std::string& folder);

// Quaternion (qw, qx, qy, qz) of a rotation matrix, and back.
cv::Vec4d RotationToQuaternion(const cv::Matx33d& R);
cv::Matx33d QuaternionToRotation(const cv::Vec4d& q);

// Ground-truth pose pairs from a model: for each (name0, name1), K of both cameras and
// T_0to1 = T_1 T_0^-1; image paths under `image_root`. Throws InvalidInput for a name the
// model lacks or a distorted camera (undistort first, e.g. `colmap image_undistorter`).
std::vector<PosePair> PosePairsFromModel(
    const ColmapModel& model, const std::vector<std::pair<std::string, std::string>>& names,
    const std::string& image_root);

}  // namespace eto
