// Which pairs of a folder of images to match: exhaustive, sequential, or from a list; and
// the deterministic split of a pair list into shards for job schedulers.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace eto::batch {

// Two images by name: paths relative to the images folder, '/'-separated (as COLMAP names
// them; eto::ListImages in eto/io/image_io.h lists a folder so).
struct ImagePair {
  std::string name0, name1;
  bool operator==(const ImagePair& o) const { return name0 == o.name0 && name1 == o.name1; }
};

// Every unordered pair (i < j) of `names`, in order.
std::vector<ImagePair> ExhaustivePairs(const std::vector<std::string>& names);
// Each image with the next `k` images in sorted order (video frames).
std::vector<ImagePair> SequentialPairs(const std::vector<std::string>& names, int k);
// A pair list file: "name0 name1" per line (further tokens are ignored, so COLMAP's and
// SuperGlue's pair files work); blank lines and '#' comments are skipped. Names must be in
// `known`; a pair listed twice (in either order) is kept once. Throws InvalidInput naming
// the file and line of a malformed line, an unknown image or a self-pair.
std::vector<ImagePair> ReadPairList(const std::string& path, const std::vector<std::string>& known);

// Shard I of N (1-based): a deterministic 1/N of the pairs, chosen by a hash of the pair's
// names, so every shard of the same list sees a disjoint part of it whatever the order or the
// machine, and adding images does not move already-assigned pairs between shards.
struct Shard {
  int index = 1, count = 1;
  // Parses "I/N" with 1 <= I <= N.
  static Shard Parse(const std::string& text);
  bool Contains(const ImagePair& pair) const;
  bool IsWhole() const { return count == 1; }
};

std::vector<ImagePair> SelectShard(const std::vector<ImagePair>& pairs, const Shard& shard);

}  // namespace eto::batch
