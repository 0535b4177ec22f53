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
// Real posed scenes with sparse ground truth (scripts/posed-gt.py's output; docs/TRAINING.md),
// layout name "colmap":
//
//   ROOT/<scene>/sparse/     COLMAP model: undistorted cameras, world-to-camera poses, 3D
//                            points with their tracks (COLMAP's pixel convention)
//   ROOT/<scene>/images/     the images, named as in the model
//
// and a pair list `<scene> <name0> <name1>` ('#' comments allowed). Depth is sparse: a pair's
// views get the points whose track holds both images, each at its projection and in the
// pixels within `radius` (2 radius + 1 square; the nearest point's depth), unknown where two
// points there disagree by more than 5 % (a depth edge between them). The occlusion check of
// DepthGroundTruth then keeps a target only where image 1 holds the same point.
//
// All: images and depth are resized to the training size (depth by nearest neighbour) and
// the intrinsics scaled with the same transform. Ground truth: DepthGroundTruth (sparse for
// "colmap": DepthPairs::Sparse).
#pragma once

#include <torch/torch.h>

#include <opencv2/core.hpp>

#include <map>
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
  // Whether the depth is known at a few points only (GroundTruth::Complete false).
  virtual bool Sparse() const { return false; }
  // Loads pairs `indices` (modulo size()) at width x height with photometric noise and the
  // view augmentation drawn from (seed, index).
  DepthPairBatch Load(const std::vector<int64_t>& indices, const PairOptions& options,
                      uint64_t seed, const torch::Device& device = torch::kCPU,
                      const ViewAugmentOptions& views = {}) const;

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

class ColmapScenePairs : public DepthPairs {
 public:
  // Reads every listed scene's model and checks the list (scenes, images and their files
  // must exist, cameras must be undistorted); `radius` in stored pixels, in [0, 16].
  ColmapScenePairs(const std::string& root, const std::string& pairs_file, int radius = 4);
  ~ColmapScenePairs() override;
  size_t size() const override { return pairs_.size(); }
  bool Sparse() const override { return true; }

 protected:
  View ReadView(size_t pair, int k) const override;
  cv::Matx44d RelativePose(size_t pair) const override;

 private:
  struct Scene;
  struct Pair {
    const Scene* scene;
    int image0, image1;  // image ids of the scene's model
    PosePair pose;       // K0, K1, T_0to1 (PosePairsFromModel)
  };
  // Checks and adds line `number` of the list (its tokens), reading its scene on first use.
  void AddPair(const std::string& pairs_file, int number, const std::vector<std::string>& tok,
               std::map<std::string, const Scene*>& by_name);
  std::string root_;
  int radius_;
  std::vector<std::unique_ptr<Scene>> scenes_;
  std::vector<Pair> pairs_;
};

// The loader of `layout` ("scannet", "megadepth" or "colmap").
std::unique_ptr<DepthPairs> OpenDepthPairs(const std::string& layout, const std::string& root,
                                           const std::string& pairs_file);
std::vector<std::string> DepthLayoutNames();

}  // namespace eto::data
