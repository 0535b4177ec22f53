// Turning stored pair matches into COLMAP's tables: one keypoint list per image (semi-dense
// matches merged into shared keypoints so that tracks form), one-to-one matches per pair,
// and geometric verification (a fundamental matrix) into two_view_geometries.
#pragma once

#include <cstdint>
#include <string>
#include <opencv2/core.hpp>
#include <unordered_map>
#include <vector>

#include "eto/batch/match_database.h"
#include "eto/batch/track_graph.h"

namespace eto::batch {

// How an image's points across its pairs become COLMAP keypoints, and so how tracks form.
enum class Tracks {
  // Points closer than merge_radius_px share one keypoint: a detector's keypoints (identical
  // in every pair) and any matches that land near each other.
  kMerged,
  // eto's semi-dense matches are anchored: image 0's points are the same grid points in every
  // pair, image 1's land anywhere. Anchors shared across pairs are one keypoint; a point as
  // image 1 joins the nearest of its image's own anchors within merge_radius_px (so that a
  // track runs on through that anchor's pairs) or stays its own keypoint: two matches of
  // different anchors that land near each other never share one. The keypoint budget keeps
  // whole tracks: it picks each image's anchors (about max_keypoints / (1 + its anchors' mean
  // matches), spread and ranked as SelectKeypoints does), then their matches in the other
  // images.
  kAnchored,
};

// "merged" or "anchored" (the CLI's and Python's names); throws InvalidInput otherwise.
Tracks ParseTracks(const std::string& name);

struct ColmapOptions {
  // Merged by default: anchored tracks registered as many of 50 phone-video frames at 0.47 px
  // against 0.83, but 46 of a held-apart scene's 64 frames against 61 (docs/EXPERIMENTS.md).
  Tracks tracks = Tracks::kMerged;
  // kMerged: points of one image closer than this (original pixels) share one keypoint;
  // kAnchored: how near one of its image's anchors a match joins it. -1: the tracks' own
  // (MergeRadius).
  double merge_radius_px = -1;
  // merge_radius_px, or the tracks' own: merged 2 px; anchored 1 px (on 50 phone-video frames
  // 0.47 px of reprojection error against 2 px's 0.55, docs/EXPERIMENTS.md).
  double MergeRadius() const;
  // At most this many keypoints per image, chosen by SelectKeypoints; the matches of the
  // others are left out. 0: all; -1: the matching method's own (MaxKeypoints). COLMAP's
  // mapper slows with the keypoints and matches it holds, and semi-dense matching gives
  // thousands more per image than SIFT.
  int max_keypoints = -1;
  // One camera for all images (they must share a size) instead of one per image.
  bool single_camera = false;
  // Geometric verification: fundamental-matrix RANSAC threshold (px) and confidence (COLMAP's
  // 4 px), then what a pair needs to enter two_view_geometries: at least `min_inliers`
  // inliers, making at least `min_inlier_ratio` of its one-to-one matches. min_inliers 0: the
  // matching method's own (MinInliers).
  double ransac_px = 4.0;
  double ransac_confidence = 0.9999;
  int min_inliers = 0;
  double min_inlier_ratio = 0.15;
  // Split the verified matches' inconsistent tracks (a track holding two keypoints of one
  // image: TrackGraph): the matches of the keypoints of an image a track holds twice or more
  // are left out of two_view_geometries (the matches table keeps them), the rest of the track
  // stays. On three scenes' video frames the mapper registered as many images or more, at a
  // lower median time and reprojection error, than on whole tracks (docs/EXPERIMENTS.md).
  bool split_inconsistent_tracks = true;
  // At most this many matches per pair in two_view_geometries (after the split), spread over
  // the pair's first image (SelectKeypoints) and ranked by the length of their tracks, so that
  // the long tracks stay whole; 0: all; -1: the matching method's own (MaxPairMatches).
  // COLMAP's mapper spends its time in bundle adjustments over every observation its tracks
  // hold.
  int max_pair_matches = -1;
  void Check() const;
};

// The inliers a matching method's verified pairs need by default (`matcher_signature`: the
// database's "method=NAME ..." record). Keypoint methods (SIFT, ORB, AKAZE): COLMAP's own 15.
// eto's semi-dense matches on two unrelated images come in coherent patches (each coarse cell
// follows one homography), and one fundamental matrix fits 15-140 of them by chance, at 4-25 %
// of the matches: 64, with the 15 % ratio, chosen on the training posed scenes
// (docs/EXPERIMENTS.md).
int MinInliers(const std::string& matcher_signature);

// The keypoints per image a matching method's COLMAP tables keep by default (0: all). eto:
// 2000, the fastest of 8000 / 4000 / 2000 from images to a model on a training scene's 50
// video frames with as many images registered as COLMAP's own pipeline (docs/EXPERIMENTS.md);
// keypoint methods: all (their detector already bounds them).
int MaxKeypoints(const std::string& matcher_signature);

// The verified matches per pair a matching method's COLMAP tables keep by default (0: all).
// eto: 128, against 256 and all on three scenes' video frames: the mapper 2-2.5x faster with as
// many images registered in every run, at 0.65-0.69 px against 0.58-0.63 (docs/EXPERIMENTS.md);
// keypoint methods: all.
int MaxPairMatches(const std::string& matcher_signature);

// Assigns points to keypoints: a point within `radius` of an existing keypoint joins the
// nearest one, otherwise it becomes a new keypoint (at its own position). Deterministic for
// a given order of points.
class KeypointMerger {
 public:
  explicit KeypointMerger(double radius);
  uint32_t Add(const cv::Point2f& p);
  // The keypoint at exactly p, or a new one there (whatever the radius).
  uint32_t AddExact(const cv::Point2f& p);
  // The nearest of keypoints 0 .. among - 1 within the radius (ties: the lower id), or -1.
  int64_t Nearest(const cv::Point2f& p, uint32_t among = UINT32_MAX) const;
  const std::vector<cv::Point2f>& keypoints() const { return keypoints_; }

 private:
  int64_t CellKey(int64_t cx, int64_t cy) const { return cx * 1000003 + cy; }
  int64_t Cell(float v) const;
  uint32_t Insert(const cv::Point2f& p);
  double radius_;
  std::vector<cv::Point2f> keypoints_;
  std::unordered_map<int64_t, std::vector<uint32_t>> grid_;
};

// Marks a keypoint SelectKeypoints leaves out.
inline constexpr uint32_t kDroppedKeypoint = UINT32_MAX;

// At most `max_keypoints` of an image's keypoints, spread over the image and ranked by
// `score` (a keypoint's summed match confidence over its pairs: one matched confidently in
// many pairs is a long track): the image is cut into about max_keypoints cells, and rounds
// take each cell's best keypoint not yet taken, the best first, until the budget is spent.
// Returns each keypoint's new id (kept keypoints numbered in their old order) or
// kDroppedKeypoint. max_keypoints 0, or no more keypoints than it: every keypoint, unchanged.
std::vector<uint32_t> SelectKeypoints(const std::vector<cv::Point2f>& keypoints,
                                      const std::vector<double>& score, cv::Size image_size,
                                      int max_keypoints);

// The matches of a pair kept one-to-one on merged keypoints (ids0[i], ids1[i]: match i's
// keypoint ids): the most confident match of a keypoint wins, ties by order; a match on a
// kDroppedKeypoint is never kept. Returns their indices, the most confident first. COLMAP's and
// hloc's exports keep matches so.
std::vector<size_t> OneToOneIndices(const std::vector<float>& confidence,
                                    const std::vector<uint32_t>& ids0,
                                    const std::vector<uint32_t>& ids1);

struct ColmapSummary {
  size_t images = 0, keypoints = 0, pairs = 0, verified_pairs = 0;
  size_t verified_matches = 0;  // in two_view_geometries
  // The verified matches' tracks before any split, and the matches a split left out.
  TrackCounts tracks;
  size_t split_matches = 0;
  // The per-pair budget applied (0: none) and the matches it left out.
  int max_pair_matches = 0;
  size_t capped_matches = 0;
  int min_inliers = 0;  // what a verified pair needed
  double min_inlier_ratio = 0;
  int max_keypoints = 0;  // the budget applied (0: none)
};

// Rewrites COLMAP's tables of `db` from its eto tables, in one transaction (readers see the
// old tables or the new ones). Image ids follow the sorted names (1, 2, ...); cameras are
// SIMPLE_RADIAL with f = 1.2 max(w, h) and no focal prior (COLMAP's own default); keypoints
// are in COLMAP's pixel convention (+0.5). Memory: the matches of one image at a time (and of
// a batch of pairs being verified), and about 20 bytes a keypoint for the tracks and the
// keypoints' positions.
ColmapSummary WriteColmapTables(MatchDatabase& db, const ColmapOptions& options);

}  // namespace eto::batch
