// Real training pairs with depth, intrinsics and relative pose, in two layouts.
//
// ScanNet's export layout (what the ScanNet SensReader writes and LoFTR's ScanNet
// preprocessing starts from), layout name "scannet":
//
//   ROOT/<scene>/color/<frame>.jpg          colour image (.jpg, .png or .jpeg)
//   ROOT/<scene>/depth/<frame>.png          16-bit depth in millimetres, 0 = unknown
//   ROOT/<scene>/intrinsic/intrinsic_color.txt   4x4 (or 3x3) intrinsics of the colour image
//   ROOT/<scene>/pose/<frame>.txt           4x4 camera-to-world pose
//
// and a pair list, one pair per line: `<scene> <frame0> <frame1>` ('#' comments allowed).
// The depth map is assumed registered to the colour image (ScanNet's is, up to resolution).
//
// MegaDepth's layout (MegaDepth v1 / D2-Net's undistorted reconstructions, as LoFTR reads
// them), layout name "megadepth":
//
//   ROOT/.../<scene>/dense*/imgs/<name>.<ext>     undistorted colour image
//   ROOT/.../<scene>/dense*/depths/<name>.h5      HDF5 dataset "depth": float depth in the
//                                                 reconstruction's units, <= 0 = unknown,
//                                                 the image's size
//
// and a pair list in SuperGlue's 38-token format (eto/data/pairs.h: `image0 image1 rot0 rot1
// K0[9] K1[9] T_0to1[16]`, image paths relative to ROOT, rot0 = rot1 = 0): each image's depth
// is found by replacing its last "/imgs/" with "/depths/" and its extension with ".h5". (LoFTR
// keeps the same facts in pickled scene-info .npz files; writing one line per pair from them
// gives this list.)
//
// Both: images and depth are resized to the training size (depth by nearest neighbour) and
// the intrinsics scaled with the same transform. Ground truth: DepthGroundTruth.
#pragma once

#include <torch/torch.h>

#include <opencv2/core.hpp>

#include <memory>
#include <string>
#include <vector>

#include "eto/data/homography_pairs.h"
#include "eto/data/pairs.h"

namespace eto::data {

struct DepthPairBatch {
  torch::Tensor image0, image1;  // [B, C, H, W] in [0, 1]
  torch::Tensor depth0, depth1;  // [B, H, W] in the poses' units (ScanNet: metres), 0 unknown
  torch::Tensor K0, K1;          // [B, 3, 3] at the training size
  torch::Tensor T_0to1;          // [B, 4, 4]: X1 = R X0 + t
};

// A list of depth + pose pairs in one of the layouts above.
class DepthPairs {
 public:
  virtual ~DepthPairs() = default;
  virtual size_t size() const = 0;
  // Loads pairs `indices` (modulo size()) at width x height with photometric noise drawn
  // from (seed, index).
  DepthPairBatch Load(const std::vector<int64_t>& indices, const PairOptions& options,
                      uint64_t seed, const torch::Device& device = torch::kCPU) const;

 protected:
  struct View {
    cv::Mat colour;  // 8-bit, as stored
    cv::Mat depth;   // CV_32F, same size as colour, <= 0 unknown
    cv::Matx33d K;   // intrinsics of the colour image as stored
  };
  virtual View ReadView(size_t pair, int k) const = 0;
  virtual cv::Matx44d RelativePose(size_t pair) const = 0;  // X1 = T X0
};

class ScanNetPairs : public DepthPairs {
 public:
  // Reads and checks the pair list (every referenced file must exist: InvalidInput names
  // the first missing one with its line).
  ScanNetPairs(const std::string& root, const std::string& pairs_file);
  size_t size() const override { return pairs_.size(); }

 protected:
  View ReadView(size_t pair, int k) const override;
  cv::Matx44d RelativePose(size_t pair) const override;

 private:
  struct Pair {
    std::string scene, frame0, frame1;
  };
  std::string root_;
  std::vector<Pair> pairs_;
};

class MegaDepthPairs : public DepthPairs {
 public:
  // Reads and checks the pair list (every image and depth file must exist).
  MegaDepthPairs(const std::string& root, const std::string& pairs_file);
  size_t size() const override { return pairs_.size(); }
  // The depth file of an image path (".../imgs/x.jpg" -> ".../depths/x.h5"); InvalidInput
  // when the path has no "/imgs/" folder.
  static std::string DepthPath(const std::string& image_path);

 protected:
  View ReadView(size_t pair, int k) const override;
  cv::Matx44d RelativePose(size_t pair) const override;

 private:
  std::vector<PosePair> pairs_;
};

// The loader of `layout` ("scannet" or "megadepth").
std::unique_ptr<DepthPairs> OpenDepthPairs(const std::string& layout, const std::string& root,
                                           const std::string& pairs_file);
std::vector<std::string> DepthLayoutNames();

}  // namespace eto::data
