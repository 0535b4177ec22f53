#include "eto/data/depth_pairs.h"

#include <fmt/ranges.h>

#include <opencv2/hdf.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "eto/geometry/pose.h"
#include "eto/image/image.h"
#include "eto/io/image_io.h"
#include "eto/model/image_tensor.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto::data {

namespace {

namespace fs = std::filesystem;

// The numbers of a 4x4 (or 3x3) matrix in a whitespace-separated text file, row-major.
std::vector<double> ReadMatrixValues(const std::string& path) {
  std::istringstream in(ReadFile(path, "matrix file"));
  std::vector<double> v;
  double x;
  while (in >> x) v.push_back(x);
  ETO_REQUIRE(v.size() == 16 || v.size() == 9,
              "'{}' must hold a 3x3 or 4x4 matrix, found {} numbers", path, v.size());
  return v;
}

// Intrinsics: the top-left 3x3 block of a 3x3 or 4x4 matrix file.
cv::Matx33d ReadIntrinsics(const std::string& path) {
  const std::vector<double> v = ReadMatrixValues(path);
  const int n = v.size() == 16 ? 4 : 3;
  cv::Matx33d K;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) K(r, c) = v[r * n + c];
  return K;
}

// A finite 4x4 pose.
cv::Matx44d ReadPose(const std::string& path) {
  const std::vector<double> v = ReadMatrixValues(path);
  ETO_REQUIRE(v.size() == 16, "'{}' must hold a 4x4 pose", path);
  for (double x : v) ETO_REQUIRE(std::isfinite(x), "'{}' holds a non-finite pose", path);
  return cv::Matx44d(v.data());
}

std::string ColourPath(const std::string& dir, const std::string& frame) {
  for (const char* ext : {".jpg", ".png", ".jpeg"}) {
    const std::string p = dir + "/color/" + frame + ext;
    if (fs::exists(p)) return p;
  }
  return dir + "/color/" + frame + ".jpg";
}

}  // namespace

ScanNetPairs::ScanNetPairs(const std::string& root, const std::string& pairs_file) : root_(root) {
  std::istringstream in(ReadFile(pairs_file, "pair list"));
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    std::istringstream ls(line);
    std::vector<std::string> tok;
    std::string t;
    while (ls >> t) tok.push_back(t);
    if (tok.empty() || tok[0][0] == '#') continue;
    ETO_REQUIRE(tok.size() == 3, "{}:{}: expected '<scene> <frame0> <frame1>', got {} tokens",
                pairs_file, number, tok.size());
    const std::string dir = root + "/" + tok[0];
    for (const std::string& f : {tok[1], tok[2]}) {
      for (const std::string& p :
           {ColourPath(dir, f), dir + "/depth/" + f + ".png", dir + "/pose/" + f + ".txt",
            dir + "/intrinsic/intrinsic_color.txt"})
        ETO_REQUIRE(fs::exists(p), "{}:{}: '{}' does not exist", pairs_file, number, p);
    }
    pairs_.push_back({tok[0], tok[1], tok[2]});
  }
  ETO_REQUIRE(!pairs_.empty(), "pair list '{}' lists no pairs", pairs_file);
}

DepthPairs::View ScanNetPairs::ReadView(size_t index, int k) const {
  const Pair& pair = pairs_[index];
  const std::string dir = root_ + "/" + pair.scene;
  const std::string& frame = k == 0 ? pair.frame0 : pair.frame1;
  View v;
  v.colour = LoadImage(ColourPath(dir, frame));
  const std::string depth_path = dir + "/depth/" + frame + ".png";
  const cv::Mat depth = cv::imread(depth_path, cv::IMREAD_UNCHANGED);
  ETO_REQUIRE(depth.type() == CV_16UC1, "'{}' must be a 16-bit single-channel PNG", depth_path);
  depth.convertTo(v.depth, CV_32F, 1.0 / 1000.0);
  v.K = ReadIntrinsics(dir + "/intrinsic/intrinsic_color.txt");
  return v;
}

cv::Matx44d ScanNetPairs::RelativePose(size_t index) const {
  const Pair& pair = pairs_[index];
  const std::string dir = root_ + "/" + pair.scene;
  return CameraToCamera(ReadPose(dir + "/pose/" + pair.frame0 + ".txt"),
                        ReadPose(dir + "/pose/" + pair.frame1 + ".txt"));
}

std::string MegaDepthPairs::DepthPath(const std::string& image_path) {
  const size_t at = image_path.rfind("/imgs/");
  ETO_REQUIRE(at != std::string::npos,
              "'{}': a MegaDepth image must lie in an 'imgs' folder (its depth is found in the "
              "sibling 'depths' folder)",
              image_path);
  const fs::path name = fs::path(image_path.substr(at + 6)).replace_extension(".h5");
  return image_path.substr(0, at) + "/depths/" + name.string();
}

MegaDepthPairs::MegaDepthPairs(const std::string& root, const std::string& pairs_file)
    : pairs_(ReadPosePairs(pairs_file, root)) {
  ETO_REQUIRE(!pairs_.empty(), "pair list '{}' lists no pairs", pairs_file);
  for (size_t i = 0; i < pairs_.size(); ++i) {
    const PosePair& p = pairs_[i];
    ETO_REQUIRE(p.rot0 == 0 && p.rot1 == 0,
                "{}: pair {} ({} {}) has rot0/rot1 {} {}; training pairs must be unrotated (0 0)",
                pairs_file, i + 1, p.name0, p.name1, p.rot0, p.rot1);
    for (const std::string& path : {p.image0, p.image1, DepthPath(p.image0), DepthPath(p.image1)})
      ETO_REQUIRE(fs::exists(path), "{}: pair {} ({} {}): '{}' does not exist", pairs_file, i + 1,
                  p.name0, p.name1, path);
  }
}

DepthPairs::View MegaDepthPairs::ReadView(size_t index, int k) const {
  const PosePair& p = pairs_[index];
  View v;
  const std::string& image = k == 0 ? p.image0 : p.image1;
  v.colour = LoadImage(image);
  v.K = k == 0 ? p.K0 : p.K1;
  const std::string path = DepthPath(image);
  // OpenCV's HDF5 wrapper does not report a file that is not HDF5: check its signature.
  char signature[8] = {};
  std::ifstream(path, std::ios::binary).read(signature, sizeof signature);
  ETO_REQUIRE(std::memcmp(signature, "\x89HDF\r\n\x1a\n", 8) == 0,
              "cannot read the depth map '{}': not an HDF5 file", path);
  cv::Mat depth;
  try {
    const cv::Ptr<cv::hdf::HDF5> h5 = cv::hdf::open(path);
    const bool has = h5->hlexists("depth");
    if (has) h5->dsread(depth, "depth");
    h5->close();
    ETO_REQUIRE(has, "'{}' has no dataset 'depth'", path);
  } catch (const cv::Exception& e) {
    throw InvalidInput(fmt::format("cannot read the depth map '{}': {}", path, e.what()));
  }
  ETO_REQUIRE(depth.dims == 2 && depth.channels() == 1 && !depth.empty(),
              "'{}': dataset 'depth' must be a 2-D single-channel array", path);
  depth.convertTo(v.depth, CV_32F);
  ETO_REQUIRE(v.depth.size() == v.colour.size(),
              "'{}' is {}x{}, its image '{}' {}x{}: depth and image must have the same size", path,
              v.depth.cols, v.depth.rows, image, v.colour.cols, v.colour.rows);
  cv::patchNaNs(v.depth, 0.0);
  return v;
}

cv::Matx44d MegaDepthPairs::RelativePose(size_t index) const {
  const PosePair& p = pairs_[index];
  cv::Matx44d T = cv::Matx44d::eye();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) T(r, c) = p.R(r, c);
    T(r, 3) = p.t[r];
  }
  return T;
}

std::unique_ptr<DepthPairs> OpenDepthPairs(const std::string& layout, const std::string& root,
                                           const std::string& pairs_file) {
  if (layout == "scannet") return std::make_unique<ScanNetPairs>(root, pairs_file);
  if (layout == "megadepth") return std::make_unique<MegaDepthPairs>(root, pairs_file);
  throw InvalidInput(fmt::format("unknown depth-pair layout '{}'; use {}", layout,
                                 fmt::join(DepthLayoutNames(), " or ")));
}

std::vector<std::string> DepthLayoutNames() { return {"scannet", "megadepth"}; }

DepthPairBatch DepthPairs::Load(const std::vector<int64_t>& indices, const PairOptions& o,
                                uint64_t seed, const torch::Device& device) const {
  o.Check();
  ETO_REQUIRE(size() > 0, "no depth pairs to load");
  ResizeOptions size_options;
  size_options.mode = ResizeOptions::Mode::kFixed;
  size_options.width = o.width;
  size_options.height = o.height;
  const auto as_tensor = [](const double* values, int64_t n) {
    return torch::from_blob(const_cast<double*>(values), {n, n}, torch::kDouble);
  };
  std::vector<torch::Tensor> im[2], dp[2], K[2], T;
  for (const int64_t index : indices) {
    const size_t pair = static_cast<size_t>(index) % size();
    for (int k = 0; k < 2; ++k) {
      const View v = ReadView(pair, k);
      const ResizedImage rc = ResizeImage(v.colour, size_options);
      cv::Mat rd;
      cv::resize(v.depth, rd, {o.width, o.height}, 0, 0, cv::INTER_NEAREST);
      const auto t = model::ImageToChannels(rc.image, o.in_channels).to(torch::kFloat).div(255.0);
      std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(index) * 2 + k);
      auto gen = at::detail::createCPUGenerator(rng());
      im[k].push_back(ApplyPhotometric(t, o.photometric, rng, gen).to(device));
      dp[k].push_back(torch::from_blob(rd.data, {rd.rows, rd.cols}, torch::kFloat)
                          .to(device, torch::kFloat, false, true));
      const cv::Matx33d S = rc.transform.Matrix();
      K[k].push_back(
          torch::matmul(as_tensor(S.val, 3), as_tensor(v.K.val, 3)).to(device, torch::kFloat));
    }
    const cv::Matx44d rel = RelativePose(pair);
    T.push_back(as_tensor(rel.val, 4).to(device, torch::kFloat));
  }
  return {torch::stack(im[0]), torch::stack(im[1]), torch::stack(dp[0]), torch::stack(dp[1]),
          torch::stack(K[0]),  torch::stack(K[1]),  torch::stack(T)};
}

}  // namespace eto::data
