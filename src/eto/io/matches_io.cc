#include "eto/io/matches_io.h"

#include <fmt/format.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto {

std::string MatchesToJson(const Matches& matches, const MatchInfo& info) {
  nlohmann::json rows = nlohmann::json::array();
  for (size_t i = 0; i < matches.size(); ++i) {
    rows.push_back({matches.keypoints0[i].x, matches.keypoints0[i].y, matches.keypoints1[i].x,
                    matches.keypoints1[i].y, matches.confidence[i]});
  }
  const nlohmann::json j = {{"image0", info.image0},
                            {"image1", info.image1},
                            {"method", info.method},
                            {"size0", {info.size0.width, info.size0.height}},
                            {"size1", {info.size1.width, info.size1.height}},
                            {"match_ms", info.match_ms},
                            {"num_matches", matches.size()},
                            {"matches", rows}};
  return j.dump();
}

void CheckMatchesPath(const std::string& path) {
  const std::string ext = std::filesystem::path(path).extension().string();
  ETO_REQUIRE(ext == ".json" || ext == ".txt",
              "--out '{}': matches are written as .json (with metadata) or .txt (x0 y0 x1 y1 "
              "confidence per line), not '{}'",
              path, ext);
}

void WriteMatches(const std::string& path, const Matches& matches, const MatchInfo& info) {
  CheckMatchesPath(path);
  const std::string ext = std::filesystem::path(path).extension().string();
  std::string text;
  if (ext == ".json") {
    text = MatchesToJson(matches, info) + "\n";
  } else {
    text.reserve(matches.size() * 40);
    for (size_t i = 0; i < matches.size(); ++i) {
      text += fmt::format("{:.3f} {:.3f} {:.3f} {:.3f} {:.4f}\n", matches.keypoints0[i].x,
                          matches.keypoints0[i].y, matches.keypoints1[i].x, matches.keypoints1[i].y,
                          matches.confidence[i]);
    }
  }
  WriteFileAtomic(path, text);
}

}  // namespace eto
