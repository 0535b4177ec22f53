// The tracks that verified matches form across images: connected components of (image,
// keypoint) nodes joined by the matches, each what COLMAP's mapper triangulates as one 3D
// point. A track that holds two keypoints of one image is inconsistent: merged keypoints or a
// wrong match joined two different points, and the mapper spends its bundle adjustments
// undoing them. Splitting such a track leaves out the matches of the keypoints of an image it
// holds twice or more, so that the rest of it stays a track (docs/MATCH_PAIRS.md).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace eto::batch {

struct TrackCounts {
  size_t tracks = 0;        // tracks of two or more nodes
  size_t inconsistent = 0;  // of them, holding some image twice or more
  size_t nodes = 0;         // keypoints on a track
  size_t conflicted = 0;    // keypoints of an image their track holds twice or more
};

class TrackGraph {
 public:
  // keypoints[i]: how many keypoints image i has (images numbered from 0).
  explicit TrackGraph(const std::vector<uint32_t>& keypoints);

  // Joins the tracks of keypoint k0 of image0 and k1 of image1. Throws InvalidInput for an
  // image or keypoint out of range.
  void Join(size_t image0, uint32_t k0, size_t image1, uint32_t k1);

  // Counts the tracks and marks the conflicted keypoints; call after the last Join.
  TrackCounts Analyse();

  // Whether Analyse found this keypoint's image twice or more on its track.
  bool Conflicted(size_t image, uint32_t k) const { return conflicted_[Node(image, k)] != 0; }

  // How many keypoints Analyse found on this keypoint's track (0: it holds no match).
  uint32_t Length(size_t image, uint32_t k) const { return length_[Node(image, k)]; }

 private:
  uint32_t Node(size_t image, uint32_t k) const;
  uint32_t Root(uint32_t node);

  std::vector<uint32_t> offset_;  // first node of each image, then the node count
  std::vector<uint32_t> parent_;
  std::vector<char> joined_, conflicted_;
  std::vector<uint32_t> length_;
};

}  // namespace eto::batch
