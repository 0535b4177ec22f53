// Self-supervised training pairs from single photos (SuperPoint-style): a random crop of a
// photo, and the same photo seen through a random homography, each with photometric noise;
// the homography is the dense ground truth.
//
// Decoding and the photo cache use OpenCV; sampling, warping and augmentation are torch ops
// (they run on the GPU as well, given tensors there).
#pragma once

#include <opencv2/core.hpp>
#include <torch/torch.h>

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

struct PairOptions {
  int width = 256, height = 256;  // size of both images of a pair
  int in_channels = 3;            // 3: RGB, 1: gray
  HomographySamplerOptions homography;
  PhotometricOptions photometric;
  void Check() const;
};

// A batch of pairs: images in [0, 1] (model::NormaliseImages before the network).
struct PairBatch {
  torch::Tensor image0;  // [B, C, H, W]
  torch::Tensor image1;  // [B, C, H, W]
  torch::Tensor H;       // [B, 3, 3] float: x1 ~ H x0 in pixels (pixel centres at integers)
};

// A random homography mapping image-0 pixels to image-1 pixels (both width x height),
// determined by `seed`. At least min_overlap of image 1 shows image 0 (50 draws, then the
// identity).
cv::Matx33d RandomHomography(int width, int height, const HomographySamplerOptions& options,
                             uint64_t seed);

// Photometric noise on an image [C, H, W] in [0, 1], drawn from rng (scalars) and gen (noise).
torch::Tensor ApplyPhotometric(torch::Tensor image, const PhotometricOptions& options,
                               std::mt19937_64& rng, torch::Generator& gen);

// Fraction of image 1 (w x h) whose pre-image under H lies inside image 0 (on a 12x12 grid).
double Overlap(const cv::Matx33d& H, int w, int h);

// Photos from a folder (recursively: jpg, jpeg, png, ppm, pgm, bmp, tif, tiff, webp), decoded
// once and cached in memory, downscaled so their shorter side is at most `cache_side`.
// Split deterministically by file name into training and validation photos.
class PhotoCollection {
 public:
  // validation_every: every n-th photo (in sorted order) is held apart for validation.
  PhotoCollection(const std::string& folder, int in_channels, int cache_side,
                  int validation_every = 20);
  size_t train_size() const { return train_.size(); }
  size_t validation_size() const { return validation_.size(); }
  // [C, h, w] uint8 tensor of a photo.
  const torch::Tensor& train(size_t i) const { return train_[i]; }
  const torch::Tensor& validation(size_t i) const { return validation_[i]; }

 private:
  std::vector<torch::Tensor> train_, validation_;
};

// Makes pair `index` of a stream identified by `seed`: the same (seed, index) always gives the
// same pair, so a resumed run sees exactly the batches an uninterrupted one would.
PairBatch MakePairs(const PhotoCollection& photos, bool validation,
                    const std::vector<int64_t>& indices, uint64_t seed, const PairOptions& options,
                    const torch::Device& device = torch::kCPU);

}  // namespace eto::data
