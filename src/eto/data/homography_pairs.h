// Self-supervised training pairs from single photos (SuperPoint-style): a random crop of a
// photo, and the same photo seen through a random homography, each with photometric noise;
// the homography is the dense ground truth.
//
// Sampling, warping and augmentation are torch ops (they run on the GPU as well, given
// tensors there); photos come decoded from a folder (OpenCV, photo_folder.cc) or from a
// photo pack (raw pixels, readable without OpenCV: the GPU build's data source).
#pragma once

#include <torch/torch.h>

#include <Eigen/Core>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

namespace eto::data {

struct HomographySamplerOptions {
  double scale_min = 0.5, scale_max = 2.0;  // zoom of image 1 relative to image 0
  double rotation_deg = 60.0;               // |in-plane rotation| up to this
  double perspective = 0.3;                 // max tilt; corners move up to this x half-side
  double translation = 0.25;                // max shift, as a fraction of the crop side
  bool rotate90 = false;                    // also apply a random multiple of 90 degrees
  double min_overlap = 0.4;                 // fraction of image 1 that must show image 0
  // false: min_overlap is the fraction of image 1 showing image 0, so image 1 never zooms out
  // beyond sqrt(min_overlap) (the paper's pairs). true: the larger of that and the fraction of
  // image 0 seen in image 1, so that a zoomed-out image 1 (all of image 0 in a small part of
  // it: Oxford's boat at 2-3x) is drawn as well.
  bool overlap_either = false;
  // ASIFT's tilt (ours; for strongly foreshortened evaluation sets and wider training): image 1
  // sees the scene foreshortened to 1/t along a random direction, t log-uniform in
  // [1, tilt_max], or, with probability 1/2, image 0 does (image 1 stretched t along it). 1:
  // none, and no random draws (so recipes without it give the pairs they gave before).
  double tilt_max = 1.0;
  void Check() const;
};

struct PhotometricOptions {
  double brightness = 0.2;  // additive, fraction of the range
  double contrast = 0.3;    // multiplicative: 1 +- this
  double gamma = 0.3;       // exponent: exp(+- this)
  double noise = 0.02;      // Gaussian noise sigma, fraction of the range
  double blur_prob = 0.3;   // probability of a Gaussian blur
  double blur_sigma = 1.5;  // max blur sigma in pixels
  void Check() const;
};

// An independently moving foreground layer (beyond the paper's single-homography pairs):
// with `probability`, an elliptical region of another photo is pasted over both images of a
// pair, moving by H * D in image 1 (D: a random similarity about the region's centre) while
// the background moves by H. The pair then has two motions, a motion boundary and occlusion:
// what the segmentation (each unit choosing among its neighbouring cells' hypotheses) can
// only learn from. Under a single homography every neighbour's hypothesis is as right as the
// unit's own. 0 keeps the single-homography pairs (and their random streams) unchanged.
struct ForegroundOptions {
  double probability = 0.0;
  double size_min = 0.15, size_max = 0.35;  // ellipse semi-axes, fraction of the shorter side
  double shift = 0.15;                      // relative translation, fraction of the shorter side
  double rotation_deg = 20.0;               // relative rotation up to this
  double scale = 1.25;                      // relative zoom in [1 / scale, scale]
  void Check() const;
};

struct PairOptions {
  int width = 256, height = 256;  // size of both images of a pair
  int in_channels = 3;            // 3: RGB, 1: gray
  HomographySamplerOptions homography;
  PhotometricOptions photometric;
  ForegroundOptions foreground;
  void Check() const;
};

// Geometric augmentation of image 1 of a depth pair, so that real pairs also show the large
// rotations and zooms: with `probability`, image 1 turns about its centre by an angle uniform
// in [-rotation_deg, rotation_deg] and zooms by a factor log-uniform in [1 / zoom_max,
// zoom_max] (black where nothing is seen); its depth follows and its K becomes A K (A the
// image map), which DepthGroundTruth takes as it is
// (DepthPairs::Load in depth_pairs.h).
struct ViewAugmentOptions {
  double probability = 0.0;
  double rotation_deg = 180.0;
  double zoom_max = 2.0;
  void Check() const;
};

// A batch of pairs: images in [0, 1] (model::NormaliseImages before the network).
struct PairBatch {
  torch::Tensor image0;  // [B, C, H, W]
  torch::Tensor image1;  // [B, C, H, W]
  torch::Tensor H;       // [B, 3, 3] float: x1 ~ H x0 in pixels (pixel centres at integers)
  // Defined when foreground.probability > 0 (data::LayeredGroundTruth reads them): the
  // foreground's map x1 ~ H_fg x0 (= H in pairs without a foreground) and how much of each
  // pixel the foreground covers in image 0 / image 1 (0: none, 1: all; antialiased edges).
  torch::Tensor H_fg;   // [B, 3, 3] float
  torch::Tensor mask0;  // [B, H, W] float
  torch::Tensor mask1;  // [B, H, W] float
};

// A random homography mapping image-0 pixels to image-1 pixels (both width x height),
// determined by `seed`. At least min_overlap of image 1 shows image 0 (50 draws, then the
// identity).
Eigen::Matrix3d RandomHomography(int width, int height, const HomographySamplerOptions& options,
                                 uint64_t seed);

// Photometric noise on an image [C, H, W] in [0, 1], drawn from rng (scalars) and gen (noise).
torch::Tensor ApplyPhotometric(torch::Tensor image, const PhotometricOptions& options,
                               std::mt19937_64& rng, torch::Generator& gen);

// Fraction of image 1 (w x h) whose pre-image under H lies inside image 0 (on a 12x12 grid).
double Overlap(const Eigen::Matrix3d& H, int w, int h);

// Photos held in memory as [C, h, w] uint8 tensors, split into training and validation.
//
// From a folder (recursively: jpg, jpeg, png, ppm, pgm, bmp, tif, tiff, webp; needs the
// OpenCV build): decoded once, downscaled so their shorter side is at most `cache_side`,
// every `validation_every`-th photo in sorted name order held apart for validation.
//
// From a photo pack (a file ending in .etop): the same photos as raw pixels, written by
// `eto pack-photos` or scripts/gpu/pack_photos.py. Layout: the 8 bytes "ETOPHOTO", uint32
// version (1), uint64 header length L, L bytes of JSON {"photos": [{"split": "train" |
// "validation", "channels", "height", "width", "offset", "name"}, ...]}, then the pixels:
// photo i is channels x height x width uint8 (planar, RGB or gray) at `offset` from the end of
// the header. All integers little-endian.
class PhotoCollection {
 public:
  // A folder or a pack (chosen by the .etop extension); a pack's own channel count must equal
  // in_channels, and cache_side / validation_every apply to folders only.
  PhotoCollection(const std::string& source, int in_channels, int cache_side,
                  int validation_every = 20);
  // Writes the collection as a photo pack (atomically).
  void SavePack(const std::string& path) const;
  size_t train_size() const { return train_.size(); }
  size_t validation_size() const { return validation_.size(); }
  // [C, h, w] uint8 tensor of a photo.
  const torch::Tensor& train(size_t i) const { return train_[i]; }
  const torch::Tensor& validation(size_t i) const { return validation_[i]; }

 private:
  void LoadFolder(const std::string& folder, int in_channels, int cache_side,
                  int validation_every);  // photo_folder.cc (OpenCV)
  void LoadPack(const std::string& path, int in_channels);
  std::vector<torch::Tensor> train_, validation_;
  std::vector<std::string> train_names_, validation_names_;
};

// Makes pair `index` of a stream identified by `seed`: the same (seed, index) always gives the
// same pair, so a resumed run sees exactly the batches an uninterrupted one would.
PairBatch MakePairs(const PhotoCollection& photos, bool validation,
                    const std::vector<int64_t>& indices, uint64_t seed, const PairOptions& options,
                    const torch::Device& device = torch::kCPU);

}  // namespace eto::data
