#include "eto/data/depth_pairs.h"

#include <fmt/ranges.h>

#include <opencv2/hdf.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <random>
#include <sstream>

#include "eto/data/colmap_model.h"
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

// T_0to1 of a pose pair as a 4x4 matrix.
cv::Matx44d PoseMatrix(const PosePair& p) {
  cv::Matx44d T = cv::Matx44d::eye();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) T(r, c) = p.R(r, c);
    T(r, 3) = p.t[r];
  }
  return T;
}

// Calls visit(line number, tokens) for each `<scene> <a> <b>` line of a pair list ('#'
// comments and blank lines skipped); `form` names the tokens in the error for a bad line.
void ForEachScenePair(const std::string& pairs_file, const char* form,
                      const std::function<void(int, const std::vector<std::string>&)>& visit) {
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
    ETO_REQUIRE(tok.size() == 3, "{}:{}: expected '{}', got {} tokens", pairs_file, number, form,
                tok.size());
    visit(number, tok);
  }
}

}  // namespace

ScanNetPairs::ScanNetPairs(const std::string& root, const std::string& pairs_file) : root_(root) {
  ForEachScenePair(pairs_file, "<scene> <frame0> <frame1>",
                   [&](int number, const std::vector<std::string>& tok) {
                     const std::string dir = root + "/" + tok[0];
                     for (const std::string& f : {tok[1], tok[2]}) {
                       for (const std::string& p :
                            {ColourPath(dir, f), dir + "/depth/" + f + ".png",
                             dir + "/pose/" + f + ".txt", dir + "/intrinsic/intrinsic_color.txt"})
                         ETO_REQUIRE(fs::exists(p), "{}:{}: '{}' does not exist", pairs_file,
                                     number, p);
                     }
                     pairs_.push_back({tok[0], tok[1], tok[2]});
                   });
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

cv::Matx44d MegaDepthPairs::RelativePose(size_t index) const { return PoseMatrix(pairs_[index]); }

struct ColmapScenePairs::Scene {
  std::string dir;
  ColmapModel model;
};

ColmapScenePairs::ColmapScenePairs(const std::string& root, const std::string& pairs_file,
                                   int radius)
    : root_(root), radius_(radius) {
  ETO_REQUIRE(radius >= 0 && radius <= 16, "sparse depth radius must be in [0, 16] px, got {}",
              radius);
  std::map<std::string, const Scene*> by_name;
  ForEachScenePair(pairs_file, "<scene> <name0> <name1>",
                   [&](int number, const std::vector<std::string>& tok) {
                     AddPair(pairs_file, number, tok, by_name);
                   });
  ETO_REQUIRE(!pairs_.empty(), "pair list '{}' lists no pairs", pairs_file);
}

void ColmapScenePairs::AddPair(const std::string& pairs_file, int number,
                               const std::vector<std::string>& tok,
                               std::map<std::string, const Scene*>& by_name) {
  auto found = by_name.find(tok[0]);
  if (found == by_name.end()) {
    auto scene = std::make_unique<Scene>();
    scene->dir = root_ + "/" + tok[0];
    ETO_REQUIRE(fs::is_directory(scene->dir + "/sparse"),
                "{}:{}: '{}' has no COLMAP model sparse/ (scripts/posed-gt.py writes one)",
                pairs_file, number, scene->dir);
    scene->model = ReadColmapModel(scene->dir + "/sparse");
    for (const auto& [id, camera] : scene->model.cameras)
      ETO_REQUIRE(!camera.Distorted(),
                  "'{}/sparse': camera {} ({}) has distortion terms; undistort the scene "
                  "first (colmap image_undistorter)",
                  scene->dir, id, camera.model);
    ETO_REQUIRE(!scene->model.points.empty(),
                "'{}/sparse' has no 3D points: its sparse ground truth comes from "
                "scripts/posed-gt.py",
                scene->dir);
    found = by_name.emplace(tok[0], scene.get()).first;
    scenes_.push_back(std::move(scene));
  }
  const Scene& scene = *found->second;
  int ids[2];
  for (int k = 0; k < 2; ++k) {
    const ColmapImage* image = scene.model.FindImage(tok[1 + k]);
    ETO_REQUIRE(image != nullptr, "{}:{}: scene '{}' has no image '{}' in its model", pairs_file,
                number, tok[0], tok[1 + k]);
    const std::string path = scene.dir + "/images/" + image->name;
    ETO_REQUIRE(fs::exists(path), "{}:{}: '{}' does not exist", pairs_file, number, path);
    ids[k] = image->id;
  }
  ETO_REQUIRE(ids[0] != ids[1], "{}:{}: a pair needs two different images", pairs_file, number);
  pairs_.push_back({&scene, ids[0], ids[1],
                    PosePairsFromModel(scene.model, {{tok[1], tok[2]}}, scene.dir + "/images")[0]});
}

ColmapScenePairs::~ColmapScenePairs() = default;

DepthPairs::View ColmapScenePairs::ReadView(size_t index, int k) const {
  const Pair& pair = pairs_[index];
  const ColmapModel& model = pair.scene->model;
  const ColmapImage& image = model.images.at(k == 0 ? pair.image0 : pair.image1);
  const int other = k == 0 ? pair.image1 : pair.image0;
  const ColmapCamera& camera = model.cameras.at(image.camera_id);
  View v;
  v.colour = LoadImage(pair.scene->dir + "/images/" + image.name);
  v.K = camera.K();
  // The model's camera size is the image's: a resized copy would misplace every point.
  ETO_REQUIRE(v.colour.cols == camera.width && v.colour.rows == camera.height,
              "'{}/images/{}' is {}x{}, its camera in sparse/ {}x{}", pair.scene->dir, image.name,
              v.colour.cols, v.colour.rows, camera.width, camera.height);
  v.depth = cv::Mat::zeros(v.colour.size(), CV_32F);
  cv::Mat nearest(v.colour.size(), CV_32F, cv::Scalar(1e9));  // squared distance of its point
  cv::Mat edge = cv::Mat::zeros(v.colour.size(), CV_8U);
  const cv::Matx33d R = image.R();
  const int r = radius_;
  for (const auto& point_id : image.point3d_ids) {
    if (point_id < 0) continue;
    const auto found = model.points.find(point_id);
    if (found == model.points.end()) continue;
    const ColmapPoint3D& point = found->second;
    bool both = false;
    for (const auto& [id, index2d] : point.track) both = both || id == other;
    if (!both) continue;
    const cv::Vec3d X = R * point.xyz + image.t;
    if (!(X[2] > 0)) continue;
    const cv::Vec3d x = v.K * X;
    const double u = x[0] / x[2], w = x[1] / x[2];
    const int cu = static_cast<int>(std::lround(u)), cw = static_cast<int>(std::lround(w));
    for (int y = std::max(0, cw - r); y <= std::min(v.depth.rows - 1, cw + r); ++y) {
      for (int c = std::max(0, cu - r); c <= std::min(v.depth.cols - 1, cu + r); ++c) {
        float& z = v.depth.at<float>(y, c);
        if (z > 0 && std::abs(z - X[2]) > 0.05 * std::min<double>(z, X[2]))
          edge.at<uchar>(y, c) = 1;
        const float d2 = static_cast<float>((c - u) * (c - u) + (y - w) * (y - w));
        if (d2 < nearest.at<float>(y, c)) {
          nearest.at<float>(y, c) = d2;
          z = static_cast<float>(X[2]);
        }
      }
    }
  }
  v.depth.setTo(0, edge);
  return v;
}

cv::Matx44d ColmapScenePairs::RelativePose(size_t index) const {
  return PoseMatrix(pairs_[index].pose);
}

std::unique_ptr<DepthPairs> OpenDepthPairs(const std::string& layout, const std::string& root,
                                           const std::string& pairs_file) {
  if (layout == "scannet") return std::make_unique<ScanNetPairs>(root, pairs_file);
  if (layout == "megadepth") return std::make_unique<MegaDepthPairs>(root, pairs_file);
  if (layout == "colmap") return std::make_unique<ColmapScenePairs>(root, pairs_file);
  throw InvalidInput(fmt::format("unknown depth-pair layout '{}'; use {}", layout,
                                 fmt::join(DepthLayoutNames(), " or ")));
}

std::vector<std::string> DepthLayoutNames() { return {"scannet", "megadepth", "colmap"}; }

namespace {

// The map from a stored view onto the training canvas when their shapes differ (a portrait
// photo, a square one, for a landscape canvas): a quarter turn when the orientations differ,
// then the scale that covers the canvas, centred, the overhang cropped. Stretching a 360x640
// photo onto 512x384 would squash it 2.4 times.
cv::Matx33d CanvasMap(cv::Size stored, int width, int height) {
  const bool turn = (stored.width > stored.height) != (width > height) &&
                    stored.width != stored.height && width != height;
  const double sw = turn ? stored.height : stored.width, sh = turn ? stored.width : stored.height;
  // Quarter turn (counter-clockwise on screen): x' = y, y' = (w - 1) - x.
  const cv::Matx33d Q =
      turn ? cv::Matx33d(0, 1, 0, -1, 0, stored.width - 1.0, 0, 0, 1) : cv::Matx33d::eye();
  const double s = std::max(width / sw, height / sh);
  // Pixel centres at integers: centre (sw - 1) / 2 goes to (width - 1) / 2.
  const cv::Matx33d S(s, 0, (width - 1) / 2.0 - s * (sw - 1) / 2.0, 0, s,
                      (height - 1) / 2.0 - s * (sh - 1) / 2.0, 0, 0, 1);
  return S * Q;
}

bool SameShape(cv::Size stored, int width, int height) {
  return std::abs(static_cast<double>(stored.width) / stored.height -
                  static_cast<double>(width) / height) < 0.01 * width / height;
}

cv::Matx23d Affine(const cv::Matx33d& A) {
  return {A(0, 0), A(0, 1), A(0, 2), A(1, 0), A(1, 1), A(1, 2)};
}

}  // namespace

DepthPairBatch DepthPairs::Load(const std::vector<int64_t>& indices, const PairOptions& o,
                                uint64_t seed, const torch::Device& device,
                                const ViewAugmentOptions& views) const {
  o.Check();
  views.Check();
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
      cv::Mat colour, rd;
      cv::Matx33d S;
      if (SameShape(v.colour.size(), o.width, o.height)) {
        const ResizedImage rc = ResizeImage(v.colour, size_options);
        colour = rc.image;
        S = rc.transform.Matrix();
        cv::resize(v.depth, rd, {o.width, o.height}, 0, 0, cv::INTER_NEAREST);
      } else {
        S = CanvasMap(v.colour.size(), o.width, o.height);
        cv::warpAffine(v.colour, colour, Affine(S), {o.width, o.height}, cv::INTER_LINEAR);
        cv::warpAffine(v.depth, rd, Affine(S), {o.width, o.height}, cv::INTER_NEAREST);
      }
      std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(index) * 2 + k);
      if (k == 1 && views.probability > 0) {
        // Drawn whether or not it applies, so that the draws of later steps stay put.
        std::uniform_real_distribution<double> u01(0, 1),
            turn(-views.rotation_deg, views.rotation_deg),
            log_zoom(-std::log(views.zoom_max), std::log(views.zoom_max));
        const bool apply = u01(rng) < views.probability;
        const double angle = turn(rng), zoom = std::exp(log_zoom(rng));
        if (apply) {
          const cv::Matx23d A = cv::getRotationMatrix2D(
              cv::Point2f((o.width - 1) / 2.0f, (o.height - 1) / 2.0f), angle, zoom);
          cv::Mat turned, turned_depth;
          cv::warpAffine(colour, turned, A, colour.size(), cv::INTER_LINEAR);
          cv::warpAffine(rd, turned_depth, A, rd.size(), cv::INTER_NEAREST);
          colour = turned;
          rd = turned_depth;
          S = cv::Matx33d(A(0, 0), A(0, 1), A(0, 2), A(1, 0), A(1, 1), A(1, 2), 0, 0, 1) * S;
        }
      }
      const auto t = model::ImageToChannels(colour, o.in_channels).to(torch::kFloat).div(255.0);
      auto gen = at::detail::createCPUGenerator(rng());
      im[k].push_back(ApplyPhotometric(t, o.photometric, rng, gen).to(device));
      dp[k].push_back(torch::from_blob(rd.data, {rd.rows, rd.cols}, torch::kFloat)
                          .to(device, torch::kFloat, false, true));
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
