// The results store of batch matching: one SQLite file that is at once a COLMAP database
// (the tables of COLMAP 3.8, filled by WriteColmapTables) and eto's own record of the raw
// matches, from which the COLMAP tables are derived.
//
// eto's tables (coordinates in eto's convention: original pixels, centres at integers):
//   eto_meta(key TEXT PRIMARY KEY, value TEXT)      "matcher": how the matches were made
//   eto_images(name TEXT PRIMARY KEY, width, height) every image a stored pair uses
//   eto_pairs(name0, name1, rows, data BLOB, PRIMARY KEY(name0, name1))
//       data: rows x 5 little-endian float32, "x0 y0 x1 y1 confidence" per match
// Each pair is written in its own transaction, so a process killed at any moment leaves
// every finished pair complete and no partial one: a rerun skips exactly the stored pairs.
#pragma once

#include <SQLiteCpp/Database.h>

#include <functional>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "eto/batch/pair_list.h"
#include "eto/matching/matches.h"

namespace eto::batch {

struct StoredImage {
  std::string name;
  int width = 0, height = 0;
};

class MatchDatabase {
 public:
  // Opens `path`, creating it (and the schema) when missing. Throws InvalidInput when the
  // file is not an SQLite database or cannot be opened for writing.
  // A file that already holds tables but not eto's (a COLMAP database, another program's
  // SQLite file) is refused unless `adopt_foreign`, so that eto never rewrites what it did not
  // make. The database is locked for this object's life (flock): a second process opening it
  // is refused with a message instead of matching the same pairs twice.
  explicit MatchDatabase(const std::string& path, bool adopt_foreign = false);
  ~MatchDatabase();
  MatchDatabase(const MatchDatabase&) = delete;
  MatchDatabase& operator=(const MatchDatabase&) = delete;

  const std::string& path() const { return path_; }

  // Records how matches are made (method and options) on first use; later, refuses a
  // different one, so one database never mixes two matchers. Throws InvalidInput.
  void CheckMatcher(const std::string& signature);
  std::string Matcher() const;  // "" when none is recorded yet

  void AddImage(const StoredImage& image);
  std::vector<StoredImage> Images() const;  // sorted by name

  // Stores one pair's matches atomically (replacing an earlier result for the same pair).
  void AddPair(const ImagePair& pair, const Matches& matches);
  // The pairs already stored, as (name0, name1).
  std::set<std::pair<std::string, std::string>> StoredPairs() const;
  size_t PairCount() const;
  // Visits the stored pairs sorted by (name0, name1).
  void ForEachPair(const std::function<void(const ImagePair&, const Matches&)>& visit) const;
  // Visits the stored pairs that involve image `name` (as name0 or name1), sorted.
  void ForEachPairOf(const std::string& name,
                     const std::function<void(const ImagePair&, const Matches&)>& visit) const;

  // Copies images and pairs of another eto database into this one (pairs already here are
  // kept); refuses a database made by a different matcher. Throws InvalidInput.
  void MergeFrom(const std::string& other_path);

  SQLite::Database& sql() { return *db_; }

 private:
  // Closes the database and drops the lock.
  void Release();

  std::string path_;
  std::unique_ptr<SQLite::Database> db_;
  int lock_fd_ = -1;
};

// Matches <-> the blob layout of eto_pairs.
std::string EncodeMatches(const Matches& matches);
Matches DecodeMatches(const void* data, size_t bytes, int64_t rows);

}  // namespace eto::batch
