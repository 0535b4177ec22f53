#include "eto/data/depth_pairs.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <random>
#include <sstream>

#include "eto/image/image.h"
#include "eto/io/image_io.h"
#include "eto/model/image_tensor.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto::data {

namespace {

namespace fs = std::filesystem;

// A 4x4 (or 3x3) matrix from a whitespace-separated text file.
torch::Tensor ReadMatrix(const std::string& path, int want) {
  std::istringstream in(ReadFile(path, "matrix file"));
  std::vector<double> v;
  double x;
  while (in >> x) v.push_back(x);
  ETO_REQUIRE(v.size() == 16 || v.size() == 9, "'{}' must hold a 3x3 or 4x4 matrix, found {} numbers",
              path, v.size());
  const int n = v.size() == 16 ? 4 : 3;
  auto m = torch::from_blob(v.data(), {n, n}, torch::kDouble).clone();
  if (want == 3) return m.narrow(0, 0, 3).narrow(1, 0, 3).contiguous();
  ETO_REQUIRE(n == 4, "'{}' must hold a 4x4 pose", path);
  ETO_REQUIRE(torch::isfinite(m).all().item<bool>(), "'{}' holds a non-finite pose", path);
  return m;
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
      for (const std::string& p : {ColourPath(dir, f), dir + "/depth/" + f + ".png",
                                   dir + "/pose/" + f + ".txt",
                                   dir + "/intrinsic/intrinsic_color.txt"})
        ETO_REQUIRE(fs::exists(p), "{}:{}: '{}' does not exist", pairs_file, number, p);
    }
    pairs_.push_back({tok[0], tok[1], tok[2]});
  }
  ETO_REQUIRE(!pairs_.empty(), "pair list '{}' lists no pairs", pairs_file);
}

DepthPairBatch ScanNetPairs::Load(const std::vector<int64_t>& indices, const PairOptions& o,
                                  uint64_t seed, const torch::Device& device) const {
  o.Check();
  ResizeOptions size;
  size.mode = ResizeOptions::Mode::kFixed;
  size.width = o.width;
  size.height = o.height;
  std::vector<torch::Tensor> im[2], dp[2], K[2], T;
  for (const int64_t index : indices) {
    const Pair& pair = pairs_[static_cast<size_t>(index) % pairs_.size()];
    const std::string dir = root_ + "/" + pair.scene;
    const torch::Tensor Kc = ReadMatrix(dir + "/intrinsic/intrinsic_color.txt", 3);
    torch::Tensor pose[2];
    for (int k = 0; k < 2; ++k) {
      const std::string& frame = k == 0 ? pair.frame0 : pair.frame1;
      const cv::Mat colour = LoadImage(ColourPath(dir, frame));
      const cv::Mat depth = cv::imread(dir + "/depth/" + frame + ".png", cv::IMREAD_UNCHANGED);
      ETO_REQUIRE(depth.type() == CV_16UC1, "'{}/depth/{}.png' must be a 16-bit single-channel PNG",
                  dir, frame);
      const ResizedImage rc = ResizeImage(colour, size);
      cv::Mat rd;
      cv::resize(depth, rd, {o.width, o.height}, 0, 0, cv::INTER_NEAREST);
      const auto t = model::ImageToChannels(rc.image, o.in_channels).to(torch::kFloat).div(255.0);
      std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(index) * 2 + k);
      auto gen = at::detail::createCPUGenerator(rng());
      im[k].push_back(ApplyPhotometric(t, o.photometric, rng, gen).to(device));
      cv::Mat metres;
      rd.convertTo(metres, CV_32F, 1.0 / 1000.0);
      dp[k].push_back(torch::from_blob(metres.data, {metres.rows, metres.cols}, torch::kFloat)
                          .to(device, torch::kFloat, false, true));
      const cv::Matx33d S = rc.transform.Matrix();
      const auto St = torch::from_blob(const_cast<double*>(S.val), {3, 3}, torch::kDouble);
      K[k].push_back(torch::matmul(St, Kc).to(device, torch::kFloat));
      pose[k] = ReadMatrix(dir + "/pose/" + frame + ".txt", 4);
    }
    // Camera-to-world poses P0, P1: X1 = P1^-1 P0 X0.
    T.push_back(torch::matmul(torch::inverse(pose[1]), pose[0]).to(device, torch::kFloat));
  }
  return {torch::stack(im[0]), torch::stack(im[1]), torch::stack(dp[0]), torch::stack(dp[1]),
          torch::stack(K[0]), torch::stack(K[1]), torch::stack(T)};
}

}  // namespace eto::data
