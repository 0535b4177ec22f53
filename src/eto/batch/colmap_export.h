// Turning stored pair matches into COLMAP's tables: one keypoint list per image (semi-dense
// matches merged into shared keypoints so that tracks form), one-to-one matches per pair,
// and geometric verification (a fundamental matrix) into two_view_geometries.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <unordered_map>
#include <vector>

#include "eto/batch/match_database.h"

namespace eto::batch {

struct ColmapOptions {
  // Matches of one image closer than this (original pixels) share one keypoint.
  double merge_radius_px = 2.0;
  // One camera for all images (they must share a size) instead of one per image.
  bool single_camera = false;
  // Geometric verification: fundamental-matrix RANSAC threshold (px), confidence, and the
  // inliers a pair needs to enter two_view_geometries (COLMAP's defaults: 4 px, 15).
  double ransac_px = 4.0;
  double ransac_confidence = 0.9999;
  int min_inliers = 15;
  void Check() const;
};

// Assigns points to keypoints: a point within `radius` of an existing keypoint joins the
// nearest one, otherwise it becomes a new keypoint (at its own position). Deterministic for
// a given order of points.
class KeypointMerger {
 public:
  explicit KeypointMerger(double radius);
  uint32_t Add(const cv::Point2f& p);
  const std::vector<cv::Point2f>& keypoints() const { return keypoints_; }

 private:
  int64_t CellKey(int64_t cx, int64_t cy) const { return cx * 1000003 + cy; }
  double radius_;
  std::vector<cv::Point2f> keypoints_;
  std::unordered_map<int64_t, std::vector<uint32_t>> grid_;
};

// The matches of a pair kept one-to-one on merged keypoints (ids0[i], ids1[i]: match i's
// keypoint ids): the most confident match of a keypoint wins, ties by order. Returns their
// indices, the most confident first. COLMAP's and hloc's exports keep matches so.
std::vector<size_t> OneToOneIndices(const std::vector<float>& confidence,
                                    const std::vector<uint32_t>& ids0,
                                    const std::vector<uint32_t>& ids1);

struct ColmapSummary {
  size_t images = 0, keypoints = 0, pairs = 0, verified_pairs = 0;
};

// Rewrites COLMAP's tables of `db` from its eto tables, in one transaction (readers see the
// old tables or the new ones). Image ids follow the sorted names (1, 2, ...); cameras are
// SIMPLE_RADIAL with f = 1.2 max(w, h) and no focal prior (COLMAP's own default); keypoints
// are in COLMAP's pixel convention (+0.5). Memory: the matches of one image at a time.
ColmapSummary WriteColmapTables(MatchDatabase& db, const ColmapOptions& options);

}  // namespace eto::batch
