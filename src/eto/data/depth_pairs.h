// Real training pairs with depth, intrinsics and relative pose, in ScanNet's export layout
// (what the ScanNet SensReader writes and LoFTR's ScanNet preprocessing starts from):
//
//   ROOT/<scene>/color/<frame>.jpg          colour image (any format OpenCV reads)
//   ROOT/<scene>/depth/<frame>.png          16-bit depth in millimetres, 0 = unknown
//   ROOT/<scene>/intrinsic/intrinsic_color.txt   4x4 (or 3x3) intrinsics of the colour image
//   ROOT/<scene>/pose/<frame>.txt           4x4 camera-to-world pose
//
// and a pair list, one pair per line: `<scene> <frame0> <frame1>` ('#' comments allowed).
// The depth map is assumed registered to the colour image (ScanNet's is, up to resolution):
// both are resized to the training size, depth by nearest neighbour, and the colour
// intrinsics are scaled with the same transform. Ground truth: DepthGroundTruth.
#pragma once

#include <torch/torch.h>

#include <string>
#include <vector>

#include "eto/data/homography_pairs.h"

namespace eto::data {

struct DepthPairBatch {
  torch::Tensor image0, image1;  // [B, C, H, W] in [0, 1]
  torch::Tensor depth0, depth1;  // [B, H, W] metres
  torch::Tensor K0, K1;          // [B, 3, 3] at the training size
  torch::Tensor T_0to1;          // [B, 4, 4]: X1 = R X0 + t
};

class ScanNetPairs {
 public:
  // Reads and checks the pair list (every referenced file must exist: InvalidInput names
  // the first missing one with its line).
  ScanNetPairs(const std::string& root, const std::string& pairs_file);
  size_t size() const { return pairs_.size(); }
  // Loads pairs `indices` at width x height with photometric noise drawn from (seed, index).
  DepthPairBatch Load(const std::vector<int64_t>& indices, const PairOptions& options,
                      uint64_t seed, const torch::Device& device = torch::kCPU) const;

 private:
  struct Pair {
    std::string scene, frame0, frame1;
  };
  std::string root_;
  std::vector<Pair> pairs_;
};

}  // namespace eto::data
