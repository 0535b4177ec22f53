#include "eto/data/homography_pairs.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>

#include "eto/util/check.h"
#include "eto/util/framed_file.h"
#include "eto/util/fs.h"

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

using Mat3 = Eigen::Matrix3d;

Mat3 Translation(double x, double y) { return (Mat3() << 1, 0, x, 0, 1, y, 0, 0, 1).finished(); }

// The homography taking the 4 points src to dst (the 8x8 DLT with H33 = 1).
Mat3 FourPointHomography(const std::array<Eigen::Vector2d, 4>& src,
                         const std::array<Eigen::Vector2d, 4>& dst) {
  Eigen::Matrix<double, 8, 8> A;
  Eigen::Matrix<double, 8, 1> b;
  for (int i = 0; i < 4; ++i) {
    const double x = src[i].x(), y = src[i].y(), u = dst[i].x(), v = dst[i].y();
    A.row(2 * i) << x, y, 1, 0, 0, 0, -u * x, -u * y;
    A.row(2 * i + 1) << 0, 0, 0, x, y, 1, -v * x, -v * y;
    b(2 * i) = u;
    b(2 * i + 1) = v;
  }
  const Eigen::Matrix<double, 8, 1> h = A.fullPivLu().solve(b);
  return (Mat3() << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), 1).finished();
}

// Fraction of a grid of image-1 points whose pre-image under H lies inside image 0.
}  // namespace

double Overlap(const Eigen::Matrix3d& H, int w, int h) {
  const Mat3 Hi = H.inverse();
  int inside = 0, total = 0;
  for (int gy = 0; gy < 12; ++gy) {
    for (int gx = 0; gx < 12; ++gx) {
      const Eigen::Vector3d p =
          Hi * Eigen::Vector3d((gx + 0.5) * w / 12.0 - 0.5, (gy + 0.5) * h / 12.0 - 0.5, 1);
      const double x = p[0] / p[2], y = p[1] / p[2];
      inside += p[2] > 0 && x >= -0.5 && x <= w - 0.5 && y >= -0.5 && y <= h - 0.5;
      ++total;
    }
  }
  return static_cast<double>(inside) / total;
}

namespace {

Mat3 SampleHomography(int w, int h, const HomographySamplerOptions& o, std::mt19937_64& rng) {
  const double cx = (w - 1) / 2.0, cy = (h - 1) / 2.0, half = std::max(w, h) / 2.0;
  for (int attempt = 0; attempt < 50; ++attempt) {
    // Perspective: move the corners of the centred square [-1, 1]^2 by up to +-perspective/2.
    const std::array<Eigen::Vector2d, 4> src = {Eigen::Vector2d(-1, -1), Eigen::Vector2d(1, -1),
                                                Eigen::Vector2d(1, 1), Eigen::Vector2d(-1, 1)};
    std::array<Eigen::Vector2d, 4> dst;
    for (int k = 0; k < 4; ++k) {
      // y before x: the order in which the earlier code's arguments were evaluated (GCC,
      // right to left), so that every (seed, index) still gives the pair it gave before.
      const double dy = Uniform(rng, -0.5, 0.5) * o.perspective;
      const double dx = Uniform(rng, -0.5, 0.5) * o.perspective;
      dst[k] = src[k] + Eigen::Vector2d(dx, dy);
    }
    const Mat3 P = FourPointHomography(src, dst);
    const double s = std::exp(Uniform(rng, std::log(o.scale_min), std::log(o.scale_max)));
    double r = Uniform(rng, -o.rotation_deg, o.rotation_deg) * M_PI / 180.0;
    if (o.rotate90) r += M_PI / 2 * std::uniform_int_distribution<int>(0, 3)(rng);
    const Mat3 RS = (Mat3() << s * std::cos(r), -s * std::sin(r), 0, s * std::sin(r),
                     s * std::cos(r), 0, 0, 0, 1)
                        .finished();
    const double tx = Uniform(rng, -o.translation, o.translation) * 2.0;
    const double ty = Uniform(rng, -o.translation, o.translation) * 2.0;
    // Tilt: T = R(-phi) diag(f, 1) R(phi), f = 1 / t (image 1 foreshortened) or t.
    Mat3 T = Mat3::Identity();
    if (o.tilt_max > 1) {
      const double t = std::exp(Uniform(rng, 0.0, std::log(o.tilt_max)));
      const double phi = Uniform(rng, 0.0, M_PI);
      const double f = Uniform(rng, 0.0, 1.0) < 0.5 ? 1.0 / t : t;
      const double c = std::cos(phi), sn = std::sin(phi);
      const Mat3 R = (Mat3() << c, -sn, 0, sn, c, 0, 0, 0, 1).finished();
      T = R.transpose() * (Mat3() << f, 0, 0, 0, 1, 0, 0, 0, 1).finished() * R;
    }
    // In coordinates centred on the image and scaled by half its longer side.
    const Mat3 N =
        (Mat3() << 1 / half, 0, 0, 0, 1 / half, 0, 0, 0, 1).finished() * Translation(-cx, -cy);
    const Mat3 Hn = Translation(tx, ty) * RS * T * P;
    Mat3 H = N.inverse() * Hn * N;
    H /= H(2, 2);
    const double overlap = o.overlap_either ? std::max(Overlap(H, w, h), Overlap(H.inverse(), w, h))
                                            : Overlap(H, w, h);
    if (overlap >= o.min_overlap) return H;
  }
  return Mat3::Identity();  // every draw failed the overlap rule: no warp at all
}

// Samples photo [1, C, ph, pw] (float) at M x for every pixel x of a w x h image: [C, h, w].
torch::Tensor Warp(const torch::Tensor& photo, const Mat3& M, int w, int h) {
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
                        F::GridSampleFuncOptions()
                            .mode(torch::kBilinear)
                            .padding_mode(torch::kZeros)
                            .align_corners(false))
      .squeeze(0);
}

// How much of each pixel of a w x h image an ellipse covers: G maps pixels (projectively) to
// the ellipse's frame, where it is the unit disc; `edge_px` pixels per unit of that frame
// (the shorter semi-axis) set a ~1-px antialiased edge. [h, w].
torch::Tensor EllipseCoverage(const Mat3& G, double edge_px, int w, int h,
                              const torch::TensorOptions& opts) {
  const auto ys = torch::arange(h, opts), xs = torch::arange(w, opts);
  const auto grid = torch::meshgrid({ys, xs}, "ij");
  const auto y = grid[0], x = grid[1];
  const auto z = G(2, 0) * x + G(2, 1) * y + G(2, 2);
  const auto u = (G(0, 0) * x + G(0, 1) * y + G(0, 2)) / z;
  const auto v = (G(1, 0) * x + G(1, 1) * y + G(1, 2)) / z;
  const auto r = torch::sqrt(u * u + v * v);
  return (0.5 - (r - 1) * edge_px).clamp(0, 1).masked_fill(z <= 0, 0.0);
}

// A random w x h crop of a [1, C, ph, pw] photo at a random scale a (photo pixels per crop
// pixel, 0.6-1 of the largest that fits): the map from crop pixels to photo pixels.
Mat3 RandomCrop(const torch::Tensor& photo, int w, int h, std::mt19937_64& rng) {
  const double pw = photo.size(3), ph = photo.size(2);
  const double a = std::min(pw / w, ph / h) * Uniform(rng, 0.6, 1.0);
  const double ox = Uniform(rng, 0, pw - a * w), oy = Uniform(rng, 0, ph - a * h);
  return (Mat3() << a, 0, 0.5 * a - 0.5 + ox, 0, a, 0.5 * a - 0.5 + oy, 0, 0, 1).finished();
}

struct Layer {
  torch::Tensor image0, image1;  // [C, h, w]
  torch::Tensor mask0, mask1;    // [h, w]
  Mat3 H_fg;
};

// Pastes a foreground ellipse cut from `photo` over bg0 / bg1 (see ForegroundOptions).
Layer PasteForeground(const torch::Tensor& photo, const torch::Tensor& bg0,
                      const torch::Tensor& bg1, const Mat3& H, const ForegroundOptions& o,
                      std::mt19937_64& rng) {
  const int h = static_cast<int>(bg0.size(1)), w = static_cast<int>(bg0.size(2));
  const double side = std::min(w, h);
  const double cx = Uniform(rng, 0.15, 0.85) * (w - 1), cy = Uniform(rng, 0.15, 0.85) * (h - 1);
  const double ra = Uniform(rng, o.size_min, o.size_max) * side;
  const double rb = Uniform(rng, o.size_min, o.size_max) * side;
  const double theta = Uniform(rng, 0, M_PI);
  // D: the foreground's own motion in image-0 pixels, a similarity about its centre.
  const double s = std::exp(Uniform(rng, -std::log(o.scale), std::log(o.scale)));
  const double r = Uniform(rng, -o.rotation_deg, o.rotation_deg) * M_PI / 180.0;
  const double tx = Uniform(rng, -o.shift, o.shift) * side;
  const double ty = Uniform(rng, -o.shift, o.shift) * side;
  const Mat3 SR =
      (Mat3() << s * std::cos(r), -s * std::sin(r), 0, s * std::sin(r), s * std::cos(r), 0, 0, 0, 1)
          .finished();
  const Mat3 D = Translation(cx + tx, cy + ty) * SR * Translation(-cx, -cy);
  const Mat3 M = RandomCrop(photo, w, h, rng);  // its texture
  // The ellipse's frame: image-0 pixels -> unit disc.
  const Mat3 E =
      (Mat3() << 1 / ra, 0, 0, 0, 1 / rb, 0, 0, 0, 1).finished() *
      (Mat3() << std::cos(theta), std::sin(theta), 0, -std::sin(theta), std::cos(theta), 0, 0, 0, 1)
          .finished() *
      Translation(-cx, -cy);
  Layer l;
  l.H_fg = H * D;
  const Mat3 back = l.H_fg.inverse();  // image-1 pixels -> image-0 pixels of the foreground
  const auto opts = bg0.options();
  const double edge = std::min(ra, rb);
  l.mask0 = EllipseCoverage(E, edge, w, h, opts);
  l.mask1 = EllipseCoverage(E * back, edge, w, h, opts);
  l.image0 = bg0 * (1 - l.mask0) + Warp(photo, M, w, h) * l.mask0;
  l.image1 = bg1 * (1 - l.mask1) + Warp(photo, M * back, w, h) * l.mask1;
  return l;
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
  ETO_REQUIRE(scale_min > 0 && scale_max >= scale_min,
              "homography: need 0 < scale_min <= scale_max");
  ETO_REQUIRE(rotation_deg >= 0 && rotation_deg <= 180, "homography: rotation_deg in [0, 180]");
  ETO_REQUIRE(perspective >= 0 && perspective < 1, "homography: perspective in [0, 1)");
  ETO_REQUIRE(translation >= 0 && translation <= 1, "homography: translation in [0, 1]");
  ETO_REQUIRE(min_overlap >= 0 && min_overlap <= 1, "homography: min_overlap in [0, 1]");
  ETO_REQUIRE(tilt_max >= 1 && tilt_max <= 10, "homography: tilt_max in [1, 10] (1: no tilt)");
}

void PhotometricOptions::Check() const {
  ETO_REQUIRE(brightness >= 0 && contrast >= 0 && contrast < 1 && gamma >= 0 && noise >= 0 &&
                  blur_prob >= 0 && blur_prob <= 1 && blur_sigma >= 0.3,
              "photometric: values out of range (contrast < 1, blur_sigma >= 0.3, probabilities in "
              "[0, 1])");
}

void ForegroundOptions::Check() const {
  ETO_REQUIRE(probability >= 0 && probability <= 1, "foreground: probability in [0, 1]");
  ETO_REQUIRE(size_min > 0 && size_max >= size_min && size_max <= 1,
              "foreground: need 0 < size_min <= size_max <= 1");
  ETO_REQUIRE(shift >= 0 && shift <= 1 && rotation_deg >= 0 && rotation_deg <= 180 && scale >= 1,
              "foreground: need shift in [0, 1], rotation_deg in [0, 180], scale >= 1");
}

void ViewAugmentOptions::Check() const {
  ETO_REQUIRE(probability >= 0 && probability <= 1,
              "view augmentation probability must be in [0, 1], got {}", probability);
  ETO_REQUIRE(rotation_deg >= 0 && rotation_deg <= 180,
              "view augmentation rotation must be in [0, 180] degrees, got {}", rotation_deg);
  ETO_REQUIRE(zoom_max >= 1 && zoom_max <= 8,
              "view augmentation zoom_max must be in [1, 8], got {}", zoom_max);
}

void PairOptions::Check() const {
  ETO_REQUIRE(width >= 32 && height >= 32 && width % 32 == 0 && height % 32 == 0,
              "pairs: width and height must be multiples of 32, got {}x{}", width, height);
  ETO_REQUIRE(in_channels == 1 || in_channels == 3, "pairs: in_channels must be 1 or 3");
  homography.Check();
  photometric.Check();
  foreground.Check();
}

Eigen::Matrix3d RandomHomography(int width, int height, const HomographySamplerOptions& options,
                                 uint64_t seed) {
  options.Check();
  std::mt19937_64 rng(Mix(seed, 0));
  return SampleHomography(width, height, options, rng);
}

PhotoCollection::PhotoCollection(const std::string& source, int in_channels, int cache_side,
                                 int validation_every) {
  ETO_REQUIRE(in_channels == 1 || in_channels == 3, "photos: in_channels must be 1 or 3");
  if (fs::path(source).extension() == ".etop")
    LoadPack(source, in_channels);
  else
    LoadFolder(source, in_channels, cache_side, validation_every);
  ETO_REQUIRE(!train_.empty() && !validation_.empty(),
              "photos '{}': too few readable photos for a training / validation split", source);
}

#ifndef ETO_WITH_OPENCV
// The torch-only build decodes no image files (photo_folder.cc needs OpenCV).
void PhotoCollection::LoadFolder(const std::string& folder, int, int, int) {
  throw InvalidInput(
      fmt::format("'{}': this torch-only build reads photo packs (.etop) only; make one with "
                  "`eto pack-photos` (OpenCV build) or scripts/gpu/pack_photos.py",
                  folder));
}
#endif

namespace {
constexpr char kPackMagic[8] = {'E', 'T', 'O', 'P', 'H', 'O', 'T', 'O'};
constexpr uint32_t kPackVersion = 1;
}  // namespace

void PhotoCollection::LoadPack(const std::string& path, int in_channels) {
  const std::string bytes = ReadFile(path, "photo pack");
  const Frame frame = ParseFrame(bytes, kPackMagic, kPackVersion, "photo pack", path);
  const auto bad = [&](const std::string& why) {
    return InvalidInput(fmt::format("photo pack '{}' is not usable: {}", path, why));
  };
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(frame.header);
    const size_t start = frame.data_start, data = bytes.size() - start;
    for (const auto& p : header.at("photos")) {
      const int64_t c = p.at("channels"), h = p.at("height"), w = p.at("width");
      const uint64_t offset = p.at("offset");
      const std::string split = p.at("split");
      if (c != in_channels)
        throw bad(fmt::format("it holds {}-channel photos, the network takes {}", c, in_channels));
      if (h < 1 || w < 1 || h > 65536 || w > 65536 || (split != "train" && split != "validation"))
        throw bad("a photo entry has a bad size or split");
      const uint64_t n = static_cast<uint64_t>(c * h * w);
      if (offset > data || n > data - offset)
        throw bad("a photo lies outside the file (truncated?)");
      auto t = torch::empty({c, h, w}, torch::kUInt8);
      std::memcpy(t.data_ptr(), bytes.data() + start + offset, n);
      (split == "train" ? train_ : validation_).push_back(t);
      (split == "train" ? train_names_ : validation_names_).push_back(p.value("name", ""));
    }
  } catch (const nlohmann::json::exception& e) {
    throw bad(fmt::format("malformed header ({})", e.what()));
  }
}

void PhotoCollection::SavePack(const std::string& path) const {
  nlohmann::json photos = nlohmann::json::array();
  std::string data;
  for (int split = 0; split < 2; ++split) {
    const auto& list = split == 0 ? train_ : validation_;
    const auto& names = split == 0 ? train_names_ : validation_names_;
    for (size_t i = 0; i < list.size(); ++i) {
      const auto t = list[i].contiguous();
      photos.push_back({{"split", split == 0 ? "train" : "validation"},
                        {"channels", t.size(0)},
                        {"height", t.size(1)},
                        {"width", t.size(2)},
                        {"offset", data.size()},
                        {"name", i < names.size() ? names[i] : ""}});
      data.append(static_cast<const char*>(t.data_ptr()), t.numel());
    }
  }
  const std::string header = nlohmann::json{{"photos", photos}}.dump();
  WriteFileAtomic(path, FrameFile(kPackMagic, kPackVersion, header, data));
}

PairBatch MakePairs(const PhotoCollection& photos, bool validation,
                    const std::vector<int64_t>& indices, uint64_t seed, const PairOptions& o,
                    const torch::Device& device) {
  o.Check();
  const int w = o.width, h = o.height;
  const size_t n = validation ? photos.validation_size() : photos.train_size();
  const bool layered = o.foreground.probability > 0;
  std::vector<torch::Tensor> im0, im1, Hs, Hf, m0, m1;
  const auto to_tensor = [&](const Mat3& M) {
    const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> Mr = M;
    return torch::from_blob(const_cast<double*>(Mr.data()), {3, 3}, torch::kDouble)
        .to(device, torch::kFloat);
  };
  for (const int64_t index : indices) {
    std::mt19937_64 rng(Mix(seed, static_cast<uint64_t>(index)));
    auto gen = at::detail::createCPUGenerator(Mix(seed + 1, static_cast<uint64_t>(index)));
    const torch::Tensor& raw = validation ? photos.validation(rng() % n) : photos.train(rng() % n);
    const auto photo = raw.to(device, torch::kFloat).div(255.0).unsqueeze(0);
    const Mat3 M0 = RandomCrop(photo, w, h, rng);
    const Mat3 H = SampleHomography(w, h, o.homography, rng);
    auto image0 = Warp(photo, M0, w, h), image1 = Warp(photo, M0 * H.inverse(), w, h);
    if (layered) {
      // Drawn only for layered recipes, so single-homography streams stay as they were.
      Mat3 H_fg = H;
      auto mask0 = torch::zeros({h, w}, image0.options()), mask1 = mask0;
      if (Uniform(rng, 0, 1) < o.foreground.probability) {
        const torch::Tensor& other =
            validation ? photos.validation(rng() % n) : photos.train(rng() % n);
        const auto fg = other.to(device, torch::kFloat).div(255.0).unsqueeze(0);
        Layer l = PasteForeground(fg, image0, image1, H, o.foreground, rng);
        image0 = l.image0;
        image1 = l.image1;
        mask0 = l.mask0;
        mask1 = l.mask1;
        H_fg = l.H_fg;
      }
      Hf.push_back(to_tensor(H_fg));
      m0.push_back(mask0);
      m1.push_back(mask1);
    }
    im0.push_back(ApplyPhotometric(image0, o.photometric, rng, gen));
    im1.push_back(ApplyPhotometric(image1, o.photometric, rng, gen));
    Hs.push_back(to_tensor(H));
  }
  PairBatch batch;
  batch.image0 = torch::stack(im0);
  batch.image1 = torch::stack(im1);
  batch.H = torch::stack(Hs);
  if (layered) {
    batch.H_fg = torch::stack(Hf);
    batch.mask0 = torch::stack(m0);
    batch.mask1 = torch::stack(m1);
  }
  return batch;
}

}  // namespace eto::data
