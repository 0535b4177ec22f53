// Generated rooms (ours): training and validation pairs with real 3D geometry, made from
// photographs. A box-shaped room (floor, ceiling, four walls) holds axis-aligned boxes;
// every face is textured with a photo (some blurred to near-flat, as blank walls are) and
// lit by one point light, so a face looks the same from every view. Several cameras look
// at one region of the room from random places; pairs of views whose covisible share lies
// in a range are kept. Each view is rendered by casting rays (supersampled, then
// area-shrunk), with its depth, pose and intrinsics, and written in ScanNet's export layout
// (eto/data/depth_pairs.h), so that `eto train` reads it with `depth_layout: "scannet"`:
//
//   ROOT/room_NNNNN/color/VV.jpg, depth/VV.png (16-bit mm), pose/VV.txt (camera-to-world),
//   ROOT/room_NNNNN/intrinsic/intrinsic_color.txt
//   ROOT/room_NNNNN/sparse/    the cameras and poses as a COLMAP text model (no points;
//                              eto/data/colmap_model.h), names relative to the room folder
//   ROOT/room_NNNNN/pairs.txt  the room's pairs by those names (`eto eval pose --scenes`)
//   ROOT/pairs.txt            `room_NNNNN VV WW` lines (training: ScanNetPairs)
//   ROOT/pairs_with_gt.txt    the same pairs in the 38-token format of eto/data/pairs.h
//                             (evaluation: `eto eval pose --pairs ROOT/pairs_with_gt.txt`)
//
// Unlike the homography pairs these have parallax, occlusion by nearer boxes, faces seen at
// grazing angles and large rotations of the camera: what indoor pairs (ScanNet) look like,
// up to their textures. Room r is drawn from (seed, r) alone, so any room can be rebuilt.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace eto::data {

struct RoomOptions {
  // Rendered views, pixels. The focal length is focal_ratio * width (ScanNet's colour
  // camera: 1165 px at 1296 wide, 0.9).
  int width = 640;
  int height = 480;
  double focal_ratio = 0.9;
  // Views per room, and at most this many of their pairs kept.
  int views = 6;
  int pairs_per_room = 6;
  // A pair is kept when the share of each view's pixels the other view also sees (same
  // surface point, not hidden) lies in [min_overlap, max_overlap].
  double min_overlap = 0.3;
  double max_overlap = 0.9;
  // Room floor sides and height, metres.
  double side_min = 3.0, side_max = 7.0;
  double height_min = 2.4, height_max = 3.2;
  // Boxes in the room (on the floor, or floating as shelves): count and side lengths, metres.
  int boxes_min = 2, boxes_max = 6;
  double box_min = 0.3, box_max = 1.4;
  // Texture density on the faces: photo pixels per metre, drawn per face.
  double texels_min = 120, texels_max = 360;
  // Share of faces whose photo is blurred and faded to almost flat.
  double plain_share = 0.2;
  // Rays per output pixel along each axis (the view is rendered this much larger and shrunk
  // with area interpolation).
  int supersample = 2;
  // Camera degradations of each rendered view (ScanNet-like frames; all 0: a sharp, clean
  // render). Per view, drawn uniformly from [0, max]: a Gaussian defocus of sigma up to
  // defocus_max px, a linear motion blur up to motion_blur_max px long in a random direction,
  // and Gaussian pixel noise of standard deviation up to noise_max (on the 0-255 scale).
  // They come from their own random stream: a room's geometry, textures and poses are the
  // same with and without them.
  double defocus_max = 0, motion_blur_max = 0, noise_max = 0;
  uint64_t seed = 0;

  // Throws InvalidInput naming the bad field.
  void Check() const;
};

struct RoomView {
  cv::Mat colour;            // CV_8UC3, width x height
  cv::Mat depth;             // CV_32F, camera-frame z in metres (> 0 everywhere)
  cv::Matx44d cam_to_world;  // x right, y down, z forward
};

struct RoomScene {
  cv::Matx33d K;  // the same for every view (pixel centres at integers)
  std::vector<RoomView> views;
  std::vector<std::pair<int, int>> pairs;  // kept view pairs (i < j)
  std::vector<double> overlaps;            // their covisible share (the smaller direction)
};

// Renders room `index` with textures drawn from `photos` (8-bit, 1 or 3 channels, any
// size; at least one). Deterministic in (options.seed, index).
RoomScene RenderRoom(const std::vector<cv::Mat>& photos, int64_t index, const RoomOptions& options);

// Renders rooms [first, first + count) and writes them under `root` in the layout above
// (appending to neither list: both are rewritten). Returns the number of pairs written.
// `progress` (may be empty) is called after each room with (rooms done, pairs so far).
int WriteRooms(const std::vector<cv::Mat>& photos, const std::string& root, int64_t first,
               int64_t count, const RoomOptions& options,
               const std::function<void(int64_t, int)>& progress = {});

}  // namespace eto::data
