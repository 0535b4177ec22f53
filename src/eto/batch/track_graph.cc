#include "eto/batch/track_graph.h"

#include <algorithm>
#include <limits>
#include <numeric>

#include "eto/util/check.h"

namespace eto::batch {

TrackGraph::TrackGraph(const std::vector<uint32_t>& keypoints) {
  offset_.reserve(keypoints.size() + 1);
  uint64_t total = 0;
  for (uint32_t n : keypoints) {
    offset_.push_back(static_cast<uint32_t>(total));
    total += n;
    ETO_REQUIRE(total < std::numeric_limits<uint32_t>::max(),
                "{} images hold more than {} keypoints: too many for one track graph",
                keypoints.size(), std::numeric_limits<uint32_t>::max() - 1);
  }
  offset_.push_back(static_cast<uint32_t>(total));
  parent_.resize(total);
  std::iota(parent_.begin(), parent_.end(), 0u);
  joined_.assign(total, 0);
  conflicted_.assign(total, 0);
  length_.assign(total, 0);
}

uint32_t TrackGraph::Node(size_t image, uint32_t k) const {
  ETO_REQUIRE(image + 1 < offset_.size(), "image {} out of range: the graph has {} images", image,
              offset_.size() - 1);
  const uint32_t count = offset_[image + 1] - offset_[image];
  ETO_REQUIRE(k < count, "keypoint {} out of range: image {} has {} keypoints", k, image, count);
  return offset_[image] + k;
}

uint32_t TrackGraph::Root(uint32_t node) {
  while (parent_[node] != node) {
    parent_[node] = parent_[parent_[node]];  // path halving
    node = parent_[node];
  }
  return node;
}

void TrackGraph::Join(size_t image0, uint32_t k0, size_t image1, uint32_t k1) {
  const uint32_t a = Node(image0, k0), b = Node(image1, k1);
  joined_[a] = joined_[b] = 1;
  const uint32_t ra = Root(a), rb = Root(b);
  if (ra != rb) parent_[std::max(ra, rb)] = std::min(ra, rb);
}

TrackCounts TrackGraph::Analyse() {
  struct Entry {
    uint32_t root, image, node;
  };
  std::vector<Entry> entries;
  for (uint32_t image = 0; image + 1 < offset_.size(); ++image)
    for (uint32_t node = offset_[image]; node < offset_[image + 1]; ++node)
      if (joined_[node]) entries.push_back({Root(node), image, node});
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    return a.root != b.root ? a.root < b.root : a.image < b.image;
  });
  std::fill(conflicted_.begin(), conflicted_.end(), 0);
  std::fill(length_.begin(), length_.end(), 0);
  TrackCounts counts;
  counts.nodes = entries.size();
  for (size_t begin = 0; begin < entries.size();) {  // one track
    size_t end = begin;
    bool inconsistent = false;
    while (end < entries.size() && entries[end].root == entries[begin].root) {
      size_t same = end;  // one image of the track
      while (same < entries.size() && entries[same].root == entries[end].root &&
             entries[same].image == entries[end].image)
        ++same;
      if (same - end > 1) {
        inconsistent = true;
        for (size_t i = end; i < same; ++i) conflicted_[entries[i].node] = 1;
        counts.conflicted += same - end;
      }
      end = same;
    }
    for (size_t i = begin; i < end; ++i)
      length_[entries[i].node] = static_cast<uint32_t>(end - begin);
    ++counts.tracks;
    if (inconsistent) ++counts.inconsistent;
    begin = end;
  }
  return counts;
}

}  // namespace eto::batch
