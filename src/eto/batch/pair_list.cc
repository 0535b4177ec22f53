#include "eto/batch/pair_list.h"

#include <algorithm>
#include <set>
#include <sstream>
#include <unordered_set>

#include "eto/util/check.h"
#include "eto/util/fs.h"
#include "eto/util/hash.h"

namespace eto::batch {

std::vector<ImagePair> ExhaustivePairs(const std::vector<std::string>& names) {
  std::vector<ImagePair> pairs;
  for (size_t i = 0; i < names.size(); ++i)
    for (size_t j = i + 1; j < names.size(); ++j) pairs.push_back({names[i], names[j]});
  return pairs;
}

std::vector<ImagePair> SequentialPairs(const std::vector<std::string>& names, int k) {
  ETO_REQUIRE(k >= 1, "--sequential needs K >= 1, got {}", k);
  std::vector<ImagePair> pairs;
  for (size_t i = 0; i < names.size(); ++i)
    for (size_t j = i + 1; j < names.size() && j <= i + static_cast<size_t>(k); ++j)
      pairs.push_back({names[i], names[j]});
  return pairs;
}

std::vector<ImagePair> ReadPairList(const std::string& path,
                                    const std::vector<std::string>& known) {
  const std::string text = ReadTextFile(path, "pairs file");
  const std::unordered_set<std::string> names(known.begin(), known.end());
  std::set<std::pair<std::string, std::string>> seen;
  std::vector<ImagePair> pairs;
  std::istringstream lines(text);
  std::string line;
  for (int number = 1; std::getline(lines, line); ++number) {
    std::istringstream tokens(line);
    std::string a, b;
    if (!(tokens >> a) || a[0] == '#') continue;
    ETO_REQUIRE(static_cast<bool>(tokens >> b), "{}:{}: expected two image names, got '{}'", path,
                number, line);
    for (const auto* n : {&a, &b})
      ETO_REQUIRE(names.count(*n), "{}:{}: image '{}' is not in the images folder", path, number,
                  *n);
    ETO_REQUIRE(a != b, "{}:{}: a pair of '{}' with itself", path, number, a);
    if (!seen.insert(std::minmax(a, b)).second) continue;
    pairs.push_back({a, b});
  }
  ETO_REQUIRE(!pairs.empty(), "pairs file '{}' lists no pair", path);
  return pairs;
}

Shard Shard::Parse(const std::string& text) {
  Shard s;
  char slash = 0;
  std::istringstream in(text);
  const bool ok = (in >> s.index >> slash >> s.count) && slash == '/' && in.peek() == EOF;
  ETO_REQUIRE(ok && s.count >= 1 && s.index >= 1 && s.index <= s.count,
              "--shard must be I/N with 1 <= I <= N (e.g. 3/8), got '{}'", text);
  return s;
}

bool Shard::Contains(const ImagePair& pair) const {
  if (count == 1) return true;
  const auto [a, b] = std::minmax(pair.name0, pair.name1);
  return static_cast<int>(Fnv1a(a + '\n' + b) % static_cast<uint64_t>(count)) == index - 1;
}

std::vector<ImagePair> SelectShard(const std::vector<ImagePair>& pairs, const Shard& shard) {
  std::vector<ImagePair> out;
  for (const auto& p : pairs)
    if (shard.Contains(p)) out.push_back(p);
  return out;
}

}  // namespace eto::batch
