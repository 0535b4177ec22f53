#include "eto/data/homography_pairs.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>

#include "eto/io/image_io.h"
#include "eto/model/image_tensor.h"
#include "eto/util/check.h"

namespace eto::data {

namespace {

namespace fs = std::filesystem;

double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

// Mixes a stream seed and an item index into an RNG seed (splitmix64).
uint64_t Mix(uint64_t seed, uint64_t index) {
  uint64_t z = seed * 0x9E3779B97F4A7C15ull + index + 0x632BE59BD9B4E019ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

cv::Matx33d Translation(double x, double y) { return {1, 0, x, 0, 1, y, 0, 0, 1}; }

// Fraction of a grid of image-1 points whose pre-image under H lies inside image 0.
}  // namespace

double Overlap(const cv::Matx33d& H, int w, int h) {
  const cv::Matx33d Hi = H.inv();
  int inside = 0, total = 0;
  for (int gy = 0; gy < 12; ++gy) {
    for (int gx = 0; gx < 12; ++gx) {
      const cv::Vec3d p = Hi * cv::Vec3d((gx + 0.5) * w / 12.0 - 0.5, (gy + 0.5) * h / 12.0 - 0.5, 1);
      const double x = p[0] / p[2], y = p[1] / p[2];
      inside += p[2] > 0 && x >= -0.5 && x <= w - 0.5 && y >= -0.5 && y <= h - 0.5;
      ++total;
    }
  }
  return static_cast<double>(inside) / total;
}

namespace {

cv::Matx33d SampleHomography(int w, int h, const HomographySamplerOptions& o,
                             std::mt19937_64& rng) {
  const double cx = (w - 1) / 2.0, cy = (h - 1) / 2.0, half = std::max(w, h) / 2.0;
  for (int attempt = 0; attempt < 50; ++attempt) {
    // Perspective: move the corners of the centred square [-1, 1]^2 by up to +-perspective/2.
    std::vector<cv::Point2f> src = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}}, dst;
    for (const auto& p : src)
      dst.emplace_back(p.x + Uniform(rng, -0.5, 0.5) * o.perspective,
                       p.y + Uniform(rng, -0.5, 0.5) * o.perspective);
    const cv::Matx33d P(cv::getPerspectiveTransform(src, dst));
    const double s = std::exp(Uniform(rng, std::log(o.scale_min), std::log(o.scale_max)));
    double r = Uniform(rng, -o.rotation_deg, o.rotation_deg) * M_PI / 180.0;
    if (o.rotate90) r += M_PI / 2 * std::uniform_int_distribution<int>(0, 3)(rng);
    const cv::Matx33d RS(s * std::cos(r), -s * std::sin(r), 0, s * std::sin(r), s * std::cos(r), 0,
                         0, 0, 1);
    const double tx = Uniform(rng, -o.translation, o.translation) * 2.0;
    const double ty = Uniform(rng, -o.translation, o.translation) * 2.0;
    // In coordinates centred on the image and scaled by half its longer side.
    const cv::Matx33d N = cv::Matx33d(1 / half, 0, 0, 0, 1 / half, 0, 0, 0, 1) * Translation(-cx, -cy);
    const cv::Matx33d Hn = Translation(tx, ty) * RS * P;
    cv::Matx33d H = N.inv() * Hn * N;
    H *= 1.0 / H(2, 2);
    if (Overlap(H, w, h) >= o.min_overlap) return H;
  }
  return cv::Matx33d::eye();  // every draw failed the overlap rule: no warp at all
}

// Samples photo [1, C, ph, pw] (float) at M x for every pixel x of a w x h image: [C, h, w].
torch::Tensor Warp(const torch::Tensor& photo, const cv::Matx33d& M, int w, int h) {
  const auto opts = torch::TensorOptions().dtype(torch::kFloat).device(photo.device());
  const auto ys = torch::arange(h, opts), xs = torch::arange(w, opts);
  const auto grid = torch::meshgrid({ys, xs}, "ij");
  const auto y = grid[0], x = grid[1];
  const auto px = M(0, 0) * x + M(0, 1) * y + M(0, 2);
  const auto py = M(1, 0) * x + M(1, 1) * y + M(1, 2);
  const auto pz = M(2, 0) * x + M(2, 1) * y + M(2, 2);
  const double pw = photo.size(3), ph = photo.size(2);
  const auto u = ((px / pz) + 0.5) / pw * 2 - 1, v = ((py / pz) + 0.5) / ph * 2 - 1;
  const auto g = torch::stack({u, v}, -1).unsqueeze(0);
  namespace F = torch::nn::functional;
  return F::grid_sample(photo, g,
                        F::GridSampleFuncOptions().mode(torch::kBilinear).padding_mode(torch::kZeros)
                            .align_corners(false))
      .squeeze(0);
}

}  // namespace

torch::Tensor ApplyPhotometric(torch::Tensor x, const PhotometricOptions& o, std::mt19937_64& rng,
                               torch::Generator& gen) {
  const double gamma = std::exp(Uniform(rng, -o.gamma, o.gamma));
  const double contrast = Uniform(rng, 1 - o.contrast, 1 + o.contrast);
  const double brightness = Uniform(rng, -o.brightness, o.brightness);
  x = x.clamp(0, 1).pow(gamma) * contrast + brightness;
  if (Uniform(rng, 0, 1) < o.blur_prob) {
    const double sigma = Uniform(rng, 0.3, o.blur_sigma);
    const int radius = std::max(1, static_cast<int>(std::ceil(2.5 * sigma)));
    auto k = torch::arange(-radius, radius + 1, x.options());
    k = torch::exp(-(k * k) / (2 * sigma * sigma));
    k = k / k.sum();
    const int64_t C = x.size(0);
    namespace F = torch::nn::functional;
    auto y = x.unsqueeze(0);
    y = F::conv2d(F::pad(y, F::PadFuncOptions({radius, radius, 0, 0}).mode(torch::kReplicate)),
                  k.view({1, 1, 1, -1}).repeat({C, 1, 1, 1}), F::Conv2dFuncOptions().groups(C));
    y = F::conv2d(F::pad(y, F::PadFuncOptions({0, 0, radius, radius}).mode(torch::kReplicate)),
                  k.view({1, 1, -1, 1}).repeat({C, 1, 1, 1}), F::Conv2dFuncOptions().groups(C));
    x = y.squeeze(0);
  }
  const double sigma = Uniform(rng, 0, o.noise);
  if (sigma > 0) x = x + sigma * torch::randn(x.sizes(), gen).to(x.device());
  return x.clamp(0, 1);
}


void HomographySamplerOptions::Check() const {
  ETO_REQUIRE(scale_min > 0 && scale_max >= scale_min, "homography: need 0 < scale_min <= scale_max");
  ETO_REQUIRE(rotation_deg >= 0 && rotation_deg <= 180, "homography: rotation_deg in [0, 180]");
  ETO_REQUIRE(perspective >= 0 && perspective < 1, "homography: perspective in [0, 1)");
  ETO_REQUIRE(translation >= 0 && translation <= 1, "homography: translation in [0, 1]");
  ETO_REQUIRE(min_overlap >= 0 && min_overlap <= 1, "homography: min_overlap in [0, 1]");
}

void PhotometricOptions::Check() const {
  ETO_REQUIRE(brightness >= 0 && contrast >= 0 && contrast < 1 && gamma >= 0 && noise >= 0 &&
                  blur_prob >= 0 && blur_prob <= 1 && blur_sigma >= 0.3,
              "photometric: values out of range (contrast < 1, blur_sigma >= 0.3, probabilities in [0, 1])");
}

void PairOptions::Check() const {
  ETO_REQUIRE(width >= 32 && height >= 32 && width % 32 == 0 && height % 32 == 0,
              "pairs: width and height must be multiples of 32, got {}x{}", width, height);
  ETO_REQUIRE(in_channels == 1 || in_channels == 3, "pairs: in_channels must be 1 or 3");
  homography.Check();
  photometric.Check();
}

cv::Matx33d RandomHomography(int width, int height, const HomographySamplerOptions& options,
                             uint64_t seed) {
  options.Check();
  std::mt19937_64 rng(Mix(seed, 0));
  return SampleHomography(width, height, options, rng);
}

PhotoCollection::PhotoCollection(const std::string& folder, int in_channels, int cache_side,
                                 int validation_every) {
  std::error_code ec;
  ETO_REQUIRE(fs::is_directory(folder, ec), "photo folder '{}' does not exist", folder);
  ETO_REQUIRE(validation_every >= 2, "validation_every must be >= 2");
  std::vector<std::string> files;
  for (auto it = fs::recursive_directory_iterator(folder, ec); it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    if (ec) break;
    if (!it->is_regular_file()) continue;
    std::string ext = it->path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    static const std::vector<std::string> kExt = {".jpg", ".jpeg", ".png", ".ppm", ".pgm",
                                                  ".bmp", ".tif", ".tiff", ".webp"};
    if (std::find(kExt.begin(), kExt.end(), ext) != kExt.end()) files.push_back(it->path().string());
  }
  std::sort(files.begin(), files.end());
  ETO_REQUIRE(files.size() >= 2, "photo folder '{}' holds {} images; at least 2 are needed", folder,
              files.size());
  for (size_t i = 0; i < files.size(); ++i) {
    cv::Mat image;
    try {
      image = LoadImage(files[i]);
    } catch (const InvalidInput&) {
      continue;  // unreadable photos are skipped, not fatal
    }
    const int shorter = std::min(image.cols, image.rows);
    if (shorter > cache_side) {
      const double s = static_cast<double>(cache_side) / shorter;
      cv::resize(image, image, cv::Size(), s, s, cv::INTER_AREA);
    }
    (i % validation_every == 0 ? validation_ : train_).push_back(
        model::ImageToChannels(image, in_channels));
  }
  ETO_REQUIRE(!train_.empty() && !validation_.empty(),
              "photo folder '{}': too few readable photos for a training / validation split", folder);
}

PairBatch MakePairs(const PhotoCollection& photos, bool validation,
                    const std::vector<int64_t>& indices, uint64_t seed, const PairOptions& o,
                    const torch::Device& device) {
  o.Check();
  const int w = o.width, h = o.height;
  const size_t n = validation ? photos.validation_size() : photos.train_size();
  std::vector<torch::Tensor> im0, im1, Hs;
  for (const int64_t index : indices) {
    std::mt19937_64 rng(Mix(seed, static_cast<uint64_t>(index)));
    auto gen = at::detail::createCPUGenerator(Mix(seed + 1, static_cast<uint64_t>(index)));
    const torch::Tensor& raw = validation ? photos.validation(rng() % n) : photos.train(rng() % n);
    const auto photo = raw.to(device, torch::kFloat).div(255.0).unsqueeze(0);
    const double pw = photo.size(3), ph = photo.size(2);
    // Crop: a w x h window of the photo at a random scale a (photo pixels per crop pixel).
    const double a_max = std::min(pw / w, ph / h);
    const double a = a_max * Uniform(rng, 0.6, 1.0);
    const double ox = Uniform(rng, 0, pw - a * w), oy = Uniform(rng, 0, ph - a * h);
    const cv::Matx33d M0(a, 0, 0.5 * a - 0.5 + ox, 0, a, 0.5 * a - 0.5 + oy, 0, 0, 1);
    const cv::Matx33d H = SampleHomography(w, h, o.homography, rng);
    im0.push_back(ApplyPhotometric(Warp(photo, M0, w, h), o.photometric, rng, gen));
    im1.push_back(ApplyPhotometric(Warp(photo, M0 * H.inv(), w, h), o.photometric, rng, gen));
    Hs.push_back(torch::from_blob(const_cast<double*>(H.val), {3, 3}, torch::kDouble)
                     .to(device, torch::kFloat));
  }
  return {torch::stack(im0), torch::stack(im1), torch::stack(Hs)};
}

}  // namespace eto::data
