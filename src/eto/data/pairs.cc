#include "eto/data/pairs.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto {

namespace {

namespace fs = std::filesystem;

struct Line {
  int number;
  std::vector<std::string> tokens;
};

// Splits a pairs file into non-empty, non-comment lines of tokens.
std::vector<Line> ReadLines(const std::string& path) {
  const std::string text = ReadTextFile(path, "pairs file");
  std::vector<Line> lines;
  std::istringstream in(text);
  std::string raw;
  int number = 0;
  while (std::getline(in, raw)) {
    ++number;
    std::istringstream ls(raw);
    Line line{number, {}};
    std::string tok;
    while (ls >> tok) line.tokens.push_back(tok);
    if (line.tokens.empty() || line.tokens[0][0] == '#') continue;
    lines.push_back(std::move(line));
  }
  ETO_REQUIRE(!lines.empty(), "pairs file '{}' lists no pairs", path);
  return lines;
}

double ParseNumber(const std::string& path, const Line& line, size_t index) {
  const std::string& tok = line.tokens[index];
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(tok.c_str(), &end);
  // strtod reports ERANGE for a tiny value (1e-308) as for a huge one: only the latter is not
  // a finite number.
  ETO_REQUIRE(end != tok.c_str() && *end == '\0' && std::isfinite(v),
              "{}:{}: token {} ('{}') is not a finite number", path, line.number, index + 1, tok);
  return v;
}

int ParseRotation(const std::string& path, const Line& line, size_t index) {
  const double v = ParseNumber(path, line, index);
  ETO_REQUIRE(v == std::floor(v) && v >= 0 && v <= 3,
              "{}:{}: token {} ('{}') must be a rotation 0, 1, 2 or 3", path, line.number,
              index + 1, line.tokens[index]);
  return static_cast<int>(v);
}

cv::Matx33d ParseMatrix3(const std::string& path, const Line& line, size_t first) {
  cv::Matx33d M;
  for (int i = 0; i < 9; ++i) M.val[i] = ParseNumber(path, line, first + i);
  return M;
}

std::string Resolve(const std::string& root, const std::string& name) {
  const fs::path p(name);
  return p.is_absolute() ? name : (fs::path(root) / p).lexically_normal().string();
}

std::string DefaultRoot(const std::string& pairs_path, const std::string& image_root) {
  if (!image_root.empty()) return image_root;
  const fs::path parent = fs::path(pairs_path).parent_path();
  return parent.empty() ? "." : parent.string();
}

}  // namespace

std::vector<std::pair<std::string, std::string>> ReadNamePairs(const std::string& path) {
  std::vector<std::pair<std::string, std::string>> pairs;
  for (const Line& line : ReadLines(path)) {
    ETO_REQUIRE(line.tokens.size() >= 2, "{}:{}: a pair needs two image names, got '{}'", path,
                line.number, line.tokens[0]);
    pairs.emplace_back(line.tokens[0], line.tokens[1]);
  }
  return pairs;
}

std::vector<std::pair<std::string, std::string>> ReadImagePairs(const std::string& path,
                                                                const std::string& image_root) {
  const std::string root = DefaultRoot(path, image_root);
  auto pairs = ReadNamePairs(path);
  for (auto& [a, b] : pairs) {
    a = Resolve(root, a);
    b = Resolve(root, b);
  }
  return pairs;
}

std::vector<HomographyPair> ReadHomographyPairs(const std::string& path,
                                                const std::string& image_root) {
  const std::string root = DefaultRoot(path, image_root);
  std::vector<HomographyPair> pairs;
  for (const Line& line : ReadLines(path)) {
    const size_t n = line.tokens.size();
    ETO_REQUIRE(n == 11 || n == 12,
                "{}:{}: expected 'image0 image1 H00 ... H22 [group]' (11 or 12 tokens), got {}",
                path, line.number, n);
    HomographyPair p;
    p.name0 = line.tokens[0];
    p.name1 = line.tokens[1];
    p.image0 = Resolve(root, p.name0);
    p.image1 = Resolve(root, p.name1);
    p.H = ParseMatrix3(path, line, 2);
    ETO_REQUIRE(std::abs(cv::determinant(p.H)) > 1e-12 * std::pow(cv::norm(p.H), 3),
                "{}:{}: the homography is singular", path, line.number);
    if (n == 12) {
      p.group = line.tokens[11];
    } else {
      const fs::path rel(p.name0);
      p.group = rel.is_relative() && rel.has_parent_path() ? rel.begin()->string() : "all";
    }
    pairs.push_back(std::move(p));
  }
  return pairs;
}

std::vector<PosePair> ReadPosePairs(const std::string& path, const std::string& image_root) {
  const std::string root = DefaultRoot(path, image_root);
  std::vector<PosePair> pairs;
  for (const Line& line : ReadLines(path)) {
    ETO_REQUIRE(line.tokens.size() == 38,
                "{}:{}: expected 38 tokens 'name0 name1 rot0 rot1 K0[9] K1[9] T_0to1[16]', got {}",
                path, line.number, line.tokens.size());
    PosePair p;
    p.name0 = line.tokens[0];
    p.name1 = line.tokens[1];
    p.image0 = Resolve(root, p.name0);
    p.image1 = Resolve(root, p.name1);
    p.rot0 = ParseRotation(path, line, 2);
    p.rot1 = ParseRotation(path, line, 3);
    p.K0 = ParseMatrix3(path, line, 4);
    p.K1 = ParseMatrix3(path, line, 13);
    double T[16];
    for (int i = 0; i < 16; ++i) T[i] = ParseNumber(path, line, 22 + i);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) p.R(r, c) = T[4 * r + c];
      p.t[r] = T[4 * r + 3];
    }
    for (const cv::Matx33d* K : {&p.K0, &p.K1}) {
      ETO_REQUIRE((*K)(0, 0) > 0 && (*K)(1, 1) > 0 && (*K)(2, 2) == 1.0,
                  "{}:{}: intrinsics must have positive focal lengths and K22 = 1", path,
                  line.number);
    }
    const double orth = cv::norm(p.R.t() * p.R - cv::Matx33d::eye());
    ETO_REQUIRE(orth < 1e-3 && cv::determinant(p.R) > 0,
                "{}:{}: the rotation part of T_0to1 is not a rotation matrix", path, line.number);
    pairs.push_back(std::move(p));
  }
  return pairs;
}

}  // namespace eto
