#include "eto/data/colmap_model.h"

#include <fmt/format.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>

#include "eto/util/check.h"
#include "eto/util/fs.h"
#include "eto/util/parse.h"

namespace eto {

namespace {

namespace fs = std::filesystem;

struct ModelInfo {
  const char* name;
  int params;
  bool one_focal;  // f cx cy ... rather than fx fy cx cy ...
  bool fisheye;    // not a pinhole projection whatever its parameters
};

// COLMAP's camera models, indexed by their model id.
constexpr ModelInfo kModels[] = {
    {"SIMPLE_PINHOLE", 3, true, false},
    {"PINHOLE", 4, false, false},
    {"SIMPLE_RADIAL", 4, true, false},
    {"RADIAL", 5, true, false},
    {"OPENCV", 8, false, false},
    {"OPENCV_FISHEYE", 8, false, true},
    {"FULL_OPENCV", 12, false, false},
    {"FOV", 5, false, false},
    {"SIMPLE_RADIAL_FISHEYE", 4, true, true},
    {"RADIAL_FISHEYE", 5, true, true},
    {"THIN_PRISM_FISHEYE", 12, false, true},
};

const ModelInfo* FindModel(const std::string& name) {
  for (const auto& m : kModels)
    if (name == m.name) return &m;
  return nullptr;
}

// Indices of cx, cy in a model's parameters.
std::pair<int, int> PrincipalPoint(const ModelInfo& m) {
  return m.one_focal ? std::pair{1, 2} : std::pair{2, 3};
}

void ShiftPrincipalPoint(ColmapCamera& c, double by) {
  const ModelInfo* m = FindModel(c.model);
  const auto [x, y] = PrincipalPoint(*m);
  c.params[x] += by;
  c.params[y] += by;
}

std::vector<std::string> Tokens(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> out;
  std::string t;
  while (in >> t) out.push_back(t);
  return out;
}

bool Skip(const std::string& line) {
  const auto t = line.find_first_not_of(" \t\r");
  return t == std::string::npos || line[t] == '#';
}

// A text file's parser: the tokens of one line, each parsed with its file and line named.
struct TextLine {
  const std::string& path;
  int number;
  std::vector<std::string> tokens;
  std::string Where() const { return fmt::format("{}:{}", path, number); }
  template <typename T>
  T Get(size_t i) const {
    ETO_REQUIRE(i < tokens.size(), "{}: expected more than {} tokens", Where(), tokens.size());
    return ParseNumber<T>(tokens[i], fmt::format("{}: token {}", Where(), i + 1));
  }
};

std::istringstream OpenText(const std::string& path) {
  return std::istringstream(ReadTextFile(path, "COLMAP model file"));
}

void ReadCamerasText(const std::string& path, ColmapModel& model, double centre) {
  auto in = OpenText(path);
  std::string raw;
  for (int number = 1; std::getline(in, raw); ++number) {
    if (Skip(raw)) continue;
    TextLine l{path, number, Tokens(raw)};
    ETO_REQUIRE(l.tokens.size() >= 4, "{}: expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS...'",
                l.Where());
    ColmapCamera c;
    c.id = l.Get<int>(0);
    c.model = l.tokens[1];
    c.width = l.Get<int>(2);
    c.height = l.Get<int>(3);
    const ModelInfo* m = FindModel(c.model);
    ETO_REQUIRE(m, "{}: unknown camera model '{}'", l.Where(), c.model);
    ETO_REQUIRE(static_cast<int>(l.tokens.size()) == 4 + m->params,
                "{}: camera model {} has {} parameters, got {}", l.Where(), c.model, m->params,
                l.tokens.size() - 4);
    ETO_REQUIRE(c.width > 0 && c.height > 0, "{}: the image size must be positive", l.Where());
    for (int i = 0; i < m->params; ++i) c.params.push_back(l.Get<double>(4 + i));
    ShiftPrincipalPoint(c, -centre);
    ETO_REQUIRE(model.cameras.emplace(c.id, c).second, "{}: camera {} appears twice", l.Where(),
                c.id);
  }
}

void ReadImagesText(const std::string& path, ColmapModel& model, double centre) {
  auto in = OpenText(path);
  std::string raw;
  for (int number = 1; std::getline(in, raw); ++number) {
    if (Skip(raw)) continue;
    TextLine l{path, number, Tokens(raw)};
    ETO_REQUIRE(l.tokens.size() >= 10,
                "{}: expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME'", l.Where());
    ColmapImage im;
    im.id = l.Get<int>(0);
    for (int i = 0; i < 4; ++i) im.q[i] = l.Get<double>(1 + i);
    for (int i = 0; i < 3; ++i) im.t[i] = l.Get<double>(5 + i);
    im.camera_id = l.Get<int>(8);
    im.name = l.tokens[9];  // as COLMAP reads it: a name has no spaces
    ETO_REQUIRE(cv::norm(im.q) > 1e-9, "{}: the quaternion is zero", l.Where());
    // The next line holds the 2D points (it may be empty).
    if (std::getline(in, raw)) {
      ++number;
      TextLine p{path, number, Tokens(raw)};
      ETO_REQUIRE(p.tokens.size() % 3 == 0,
                  "{}: expected 'X Y POINT3D_ID' triples for image {}, got {} tokens", p.Where(),
                  im.id, p.tokens.size());
      for (size_t i = 0; i < p.tokens.size(); i += 3) {
        im.points2d.emplace_back(p.Get<double>(i) - centre, p.Get<double>(i + 1) - centre);
        im.point3d_ids.push_back(p.Get<int64_t>(i + 2));
      }
    }
    const int id = im.id;
    ETO_REQUIRE(model.images.emplace(id, std::move(im)).second, "{}: image {} appears twice",
                l.Where(), id);
  }
}

void ReadPointsText(const std::string& path, ColmapModel& model) {
  auto in = OpenText(path);
  std::string raw;
  for (int number = 1; std::getline(in, raw); ++number) {
    if (Skip(raw)) continue;
    TextLine l{path, number, Tokens(raw)};
    ETO_REQUIRE(l.tokens.size() >= 8 && (l.tokens.size() - 8) % 2 == 0,
                "{}: expected 'POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)...'", l.Where());
    ColmapPoint3D p;
    p.id = l.Get<int64_t>(0);
    for (int i = 0; i < 3; ++i) p.xyz[i] = l.Get<double>(1 + i);
    for (int i = 0; i < 3; ++i) {
      const int c = l.Get<int>(4 + i);
      ETO_REQUIRE(c >= 0 && c <= 255, "{}: colour {} is not in [0, 255]", l.Where(), c);
      p.rgb[i] = static_cast<uchar>(c);
    }
    p.error = l.Get<double>(7);
    for (size_t i = 8; i < l.tokens.size(); i += 2)
      p.track.emplace_back(l.Get<int>(i), l.Get<int>(i + 1));
    const int64_t id = p.id;
    ETO_REQUIRE(model.points.emplace(id, std::move(p)).second, "{}: point {} appears twice",
                l.Where(), id);
  }
}

// A binary file read with bounds checks: every read names the file and offset it failed at.
class BinaryReader {
 public:
  explicit BinaryReader(const std::string& path)
      : path_(path), data_(ReadFile(path, "COLMAP model file")) {}
  template <typename T>
  T Read() {
    ETO_REQUIRE(data_.size() - at_ >= sizeof(T), "{}: the file ends at byte {} inside a record",
                path_, data_.size());
    T v;
    std::memcpy(&v, data_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return v;
  }
  std::string ReadString() {
    const size_t end = data_.find('\0', at_);
    ETO_REQUIRE(end != std::string::npos, "{}: a name at byte {} is not terminated", path_, at_);
    std::string s = data_.substr(at_, end - at_);
    at_ = end + 1;
    return s;
  }
  // A record count, refused when the rest of the file cannot hold that many records of at
  // least `min_bytes` each (so that a corrupt count cannot make a huge allocation).
  uint64_t ReadCount(size_t min_bytes, const char* what) {
    const uint64_t n = Read<uint64_t>();
    ETO_REQUIRE(n <= (data_.size() - at_) / std::max<size_t>(min_bytes, 1),
                "{}: {} {} at byte {} do not fit in the rest of the file", path_, n, what, at_ - 8);
    return n;
  }
  void ExpectEnd() const {
    ETO_REQUIRE(at_ == data_.size(), "{}: {} bytes after the last record", path_,
                data_.size() - at_);
  }
  std::string Where() const { return fmt::format("{} (byte {})", path_, at_); }

 private:
  std::string path_, data_;
  size_t at_ = 0;
};

void ReadCamerasBinary(const std::string& path, ColmapModel& model, double centre) {
  BinaryReader r(path);
  const uint64_t n = r.ReadCount(24, "cameras");
  for (uint64_t i = 0; i < n; ++i) {
    ColmapCamera c;
    c.id = r.Read<int32_t>();
    const int32_t model_id = r.Read<int32_t>();
    ETO_REQUIRE(model_id >= 0 && model_id < static_cast<int>(std::size(kModels)),
                "{}: unknown camera model id {}", r.Where(), model_id);
    const ModelInfo& m = kModels[model_id];
    c.model = m.name;
    const uint64_t w = r.Read<uint64_t>(), h = r.Read<uint64_t>();
    ETO_REQUIRE(w > 0 && h > 0 && w < (1u << 30) && h < (1u << 30), "{}: camera {} has size {}x{}",
                r.Where(), c.id, w, h);
    c.width = static_cast<int>(w);
    c.height = static_cast<int>(h);
    for (int k = 0; k < m.params; ++k) {
      c.params.push_back(r.Read<double>());
      ETO_REQUIRE(std::isfinite(c.params.back()), "{}: camera {} has a non-finite parameter",
                  r.Where(), c.id);
    }
    ShiftPrincipalPoint(c, -centre);
    ETO_REQUIRE(model.cameras.emplace(c.id, c).second, "{}: camera {} appears twice", r.Where(),
                c.id);
  }
  r.ExpectEnd();
}

void ReadImagesBinary(const std::string& path, ColmapModel& model, double centre) {
  BinaryReader r(path);
  const uint64_t n = r.ReadCount(4 + 7 * 8 + 4 + 1 + 8, "images");
  for (uint64_t i = 0; i < n; ++i) {
    ColmapImage im;
    im.id = r.Read<int32_t>();
    for (int k = 0; k < 4; ++k) im.q[k] = r.Read<double>();
    for (int k = 0; k < 3; ++k) im.t[k] = r.Read<double>();
    im.camera_id = r.Read<int32_t>();
    im.name = r.ReadString();
    ETO_REQUIRE(
        std::isfinite(cv::norm(im.q)) && cv::norm(im.q) > 1e-9 && std::isfinite(cv::norm(im.t)),
        "{}: image {} has a bad pose", r.Where(), im.id);
    const uint64_t points = r.ReadCount(24, "2D points");
    im.points2d.reserve(points);
    for (uint64_t k = 0; k < points; ++k) {
      const double x = r.Read<double>(), y = r.Read<double>();
      im.points2d.emplace_back(x - centre, y - centre);
      im.point3d_ids.push_back(r.Read<int64_t>());
    }
    const int id = im.id;
    ETO_REQUIRE(model.images.emplace(id, std::move(im)).second, "{}: image {} appears twice",
                r.Where(), id);
  }
  r.ExpectEnd();
}

void ReadPointsBinary(const std::string& path, ColmapModel& model) {
  BinaryReader r(path);
  const uint64_t n = r.ReadCount(8 + 24 + 3 + 8 + 8, "points");
  for (uint64_t i = 0; i < n; ++i) {
    ColmapPoint3D p;
    p.id = static_cast<int64_t>(r.Read<uint64_t>());
    for (int k = 0; k < 3; ++k) p.xyz[k] = r.Read<double>();
    for (int k = 0; k < 3; ++k) p.rgb[k] = r.Read<uint8_t>();
    p.error = r.Read<double>();
    const uint64_t track = r.ReadCount(8, "track elements");
    for (uint64_t k = 0; k < track; ++k) {
      const int32_t image = r.Read<int32_t>(), index = r.Read<int32_t>();
      p.track.emplace_back(image, index);
    }
    const int64_t id = p.id;
    ETO_REQUIRE(model.points.emplace(id, std::move(p)).second, "{}: point {} appears twice",
                r.Where(), id);
  }
  r.ExpectEnd();
}

}  // namespace

std::optional<int> ColmapModelParams(const std::string& model) {
  const ModelInfo* m = FindModel(model);
  if (!m) return std::nullopt;
  return m->params;
}

cv::Matx33d ColmapCamera::K() const {
  const ModelInfo* m = FindModel(model);
  ETO_CHECK(m && static_cast<int>(params.size()) == m->params, "camera {}: bad model", id);
  const double fx = params[0], fy = m->one_focal ? params[0] : params[1];
  const auto [x, y] = PrincipalPoint(*m);
  return {fx, 0, params[x], 0, fy, params[y], 0, 0, 1};
}

bool ColmapCamera::Distorted() const {
  const ModelInfo* m = FindModel(model);
  ETO_CHECK(m, "camera {}: bad model", id);
  if (m->fisheye) return true;
  const int first = (m->one_focal ? 3 : 4);
  for (size_t i = first; i < params.size(); ++i)
    if (params[i] != 0) return true;
  return false;
}

cv::Matx33d ColmapImage::R() const { return QuaternionToRotation(q); }

const ColmapImage* ColmapModel::FindImage(const std::string& name) const {
  for (const auto& [id, im] : images)
    if (im.name == name) return &im;
  return nullptr;
}

void ColmapModel::Check(const std::string& where) const {
  for (const auto& [id, im] : images)
    ETO_REQUIRE(cameras.count(im.camera_id),
                "{}: image {} ('{}') names camera {}, which is not "
                "in cameras",
                where, id, im.name, im.camera_id);
  for (const auto& [id, p] : points)
    for (const auto& [image, index] : p.track) {
      const auto it = images.find(image);
      ETO_REQUIRE(
          it != images.end() && index >= 0 && index < static_cast<int>(it->second.points2d.size()),
          "{}: point {} is seen in image {} at point {}, which does not exist", where, id, image,
          index);
    }
}

ColmapModel ReadColmapModel(const std::string& folder, double pixel_centre) {
  ETO_REQUIRE(std::isfinite(pixel_centre), "pixel centre must be finite");
  std::error_code ec;
  ETO_REQUIRE(fs::is_directory(folder, ec), "COLMAP model folder '{}' does not exist", folder);
  const auto file = [&](const char* stem, const char* ext) {
    return (fs::path(folder) / (std::string(stem) + ext)).string();
  };
  const bool text = fs::exists(file("cameras", ".txt"), ec);
  ETO_REQUIRE(text || fs::exists(file("cameras", ".bin"), ec),
              "COLMAP model folder '{}' has neither cameras.txt nor cameras.bin", folder);
  ColmapModel model;
  if (text) {
    ReadCamerasText(file("cameras", ".txt"), model, pixel_centre);
    ReadImagesText(file("images", ".txt"), model, pixel_centre);
    if (fs::exists(file("points3D", ".txt"), ec)) ReadPointsText(file("points3D", ".txt"), model);
  } else {
    ReadCamerasBinary(file("cameras", ".bin"), model, pixel_centre);
    ReadImagesBinary(file("images", ".bin"), model, pixel_centre);
    if (fs::exists(file("points3D", ".bin"), ec)) ReadPointsBinary(file("points3D", ".bin"), model);
  }
  model.Check(folder);
  return model;
}

void WriteColmapModelText(const ColmapModel& model, const std::string& folder) {
  std::error_code ec;
  fs::create_directories(folder, ec);
  ETO_REQUIRE(!ec, "cannot create '{}': {}", folder, ec.message());
  constexpr double kCentre = 0.5;  // COLMAP's
  std::string cameras = "# CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  for (const auto& [id, c] : model.cameras) {
    ColmapCamera shifted = c;
    ShiftPrincipalPoint(shifted, kCentre);
    cameras += fmt::format("{} {} {} {}", id, c.model, c.width, c.height);
    for (double p : shifted.params) cameras += fmt::format(" {:.17g}", p);
    cameras += "\n";
  }
  std::string images =
      "# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n# POINTS2D[] as (X, Y, "
      "POINT3D_ID)\n";
  for (const auto& [id, im] : model.images) {
    ETO_REQUIRE(!im.name.empty() && im.name.find_first_of(" \t\r\n") == std::string::npos,
                "image {}: COLMAP's text format cannot hold the name '{}' (empty or with spaces)",
                id, im.name);
    images += fmt::format("{} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {} {}\n", id,
                          im.q[0], im.q[1], im.q[2], im.q[3], im.t[0], im.t[1], im.t[2],
                          im.camera_id, im.name);
    std::string points;
    for (size_t i = 0; i < im.points2d.size(); ++i)
      points += fmt::format("{}{:.17g} {:.17g} {}", i ? " " : "", im.points2d[i].x + kCentre,
                            im.points2d[i].y + kCentre, im.point3d_ids[i]);
    images += points + "\n";
  }
  std::string points =
      "# POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n";
  for (const auto& [id, p] : model.points) {
    points += fmt::format("{} {:.17g} {:.17g} {:.17g} {} {} {} {:.17g}", id, p.xyz[0], p.xyz[1],
                          p.xyz[2], p.rgb[0], p.rgb[1], p.rgb[2], p.error);
    for (const auto& [image, index] : p.track) points += fmt::format(" {} {}", image, index);
    points += "\n";
  }
  WriteFileAtomic((fs::path(folder) / "cameras.txt").string(), cameras);
  WriteFileAtomic((fs::path(folder) / "images.txt").string(), images);
  WriteFileAtomic((fs::path(folder) / "points3D.txt").string(), points);
}

cv::Matx33d QuaternionToRotation(const cv::Vec4d& q_in) {
  const cv::Vec4d q = q_in / cv::norm(q_in);
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  return {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
          2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
          2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
}

cv::Vec4d RotationToQuaternion(const cv::Matx33d& R) {
  // Shepperd's method: the largest of the four squared components first, for stability.
  const double tr = R(0, 0) + R(1, 1) + R(2, 2);
  cv::Vec4d q;
  if (tr > 0) {
    const double s = 2 * std::sqrt(1 + tr);
    q = {s / 4, (R(2, 1) - R(1, 2)) / s, (R(0, 2) - R(2, 0)) / s, (R(1, 0) - R(0, 1)) / s};
  } else if (R(0, 0) > R(1, 1) && R(0, 0) > R(2, 2)) {
    const double s = 2 * std::sqrt(1 + R(0, 0) - R(1, 1) - R(2, 2));
    q = {(R(2, 1) - R(1, 2)) / s, s / 4, (R(0, 1) + R(1, 0)) / s, (R(0, 2) + R(2, 0)) / s};
  } else if (R(1, 1) > R(2, 2)) {
    const double s = 2 * std::sqrt(1 + R(1, 1) - R(0, 0) - R(2, 2));
    q = {(R(0, 2) - R(2, 0)) / s, (R(0, 1) + R(1, 0)) / s, s / 4, (R(1, 2) + R(2, 1)) / s};
  } else {
    const double s = 2 * std::sqrt(1 + R(2, 2) - R(0, 0) - R(1, 1));
    q = {(R(1, 0) - R(0, 1)) / s, (R(0, 2) + R(2, 0)) / s, (R(1, 2) + R(2, 1)) / s, s / 4};
  }
  if (q[0] < 0) q = -q;  // one sign for one rotation
  return q / cv::norm(q);
}

std::vector<PosePair> PosePairsFromModel(
    const ColmapModel& model, const std::vector<std::pair<std::string, std::string>>& names,
    const std::string& image_root) {
  std::vector<PosePair> pairs;
  for (const auto& [name0, name1] : names) {
    const ColmapImage* im[2] = {model.FindImage(name0), model.FindImage(name1)};
    for (int k = 0; k < 2; ++k)
      ETO_REQUIRE(im[k], "image '{}' is not in the COLMAP model", k ? name1 : name0);
    PosePair p;
    p.name0 = name0;
    p.name1 = name1;
    p.image0 = (fs::path(image_root) / name0).lexically_normal().string();
    p.image1 = (fs::path(image_root) / name1).lexically_normal().string();
    const ColmapCamera* cam[2] = {&model.cameras.at(im[0]->camera_id),
                                  &model.cameras.at(im[1]->camera_id)};
    for (int k = 0; k < 2; ++k)
      ETO_REQUIRE(!cam[k]->Distorted(),
                  "camera {} of '{}' ({}) has lens distortion: undistort the images first (e.g. "
                  "`colmap image_undistorter`), the pose protocol takes pinhole cameras",
                  cam[k]->id, im[k]->name, cam[k]->model);
    p.K0 = cam[0]->K();
    p.K1 = cam[1]->K();
    const cv::Matx33d R0 = im[0]->R(), R1 = im[1]->R();
    p.R = R1 * R0.t();
    p.t = im[1]->t - p.R * im[0]->t;
    pairs.push_back(std::move(p));
  }
  return pairs;
}

}  // namespace eto
