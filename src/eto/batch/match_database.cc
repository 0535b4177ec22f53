#include "eto/batch/match_database.h"

#include <SQLiteCpp/Statement.h>
#include <SQLiteCpp/Transaction.h>

#include <fcntl.h>
#include <fmt/ranges.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>

#include "eto/batch/colmap_schema.h"
#include "eto/util/check.h"

namespace eto::batch {

namespace {

constexpr int kColumns = 5;

const char* kEtoSchema = R"sql(
CREATE TABLE IF NOT EXISTS eto_meta (key TEXT PRIMARY KEY NOT NULL, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS eto_images (name TEXT PRIMARY KEY NOT NULL,
    width INTEGER NOT NULL, height INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS eto_pairs (name0 TEXT NOT NULL, name1 TEXT NOT NULL,
    rows INTEGER NOT NULL, data BLOB, PRIMARY KEY (name0, name1));
CREATE INDEX IF NOT EXISTS eto_pairs_by_name1 ON eto_pairs(name1);
)sql";

void ForEachRow(SQLite::Statement& q,
                const std::function<void(const ImagePair&, const Matches&)>& visit) {
  while (q.executeStep()) {
    const ImagePair pair{q.getColumn(0).getString(), q.getColumn(1).getString()};
    const auto blob = q.getColumn(3);
    visit(pair, DecodeMatches(blob.getBlob(), static_cast<size_t>(blob.getBytes()),
                              q.getColumn(2).getInt64()));
  }
}

}  // namespace

std::string EncodeMatches(const Matches& m) {
  std::vector<float> v;
  v.reserve(m.size() * kColumns);
  for (size_t i = 0; i < m.size(); ++i) {
    v.insert(v.end(), {m.keypoints0[i].x, m.keypoints0[i].y, m.keypoints1[i].x, m.keypoints1[i].y,
                       m.confidence[i]});
  }
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float));
}

Matches DecodeMatches(const void* data, size_t bytes, int64_t rows) {
  ETO_REQUIRE(rows >= 0 && bytes == static_cast<size_t>(rows) * kColumns * sizeof(float),
              "corrupt eto_pairs row: {} bytes for {} matches", bytes, rows);
  std::vector<float> v(static_cast<size_t>(rows) * kColumns);
  if (bytes) std::memcpy(v.data(), data, bytes);
  Matches m;
  m.Reserve(rows);
  for (int64_t i = 0; i < rows; ++i) {
    const float* r = &v[i * kColumns];
    m.Add({r[0], r[1]}, {r[2], r[3]}, r[4]);
  }
  return m;
}

MatchDatabase::MatchDatabase(const std::string& path, bool adopt_foreign) : path_(path) {
  const auto parent = std::filesystem::path(path).parent_path();
  std::error_code ec;
  ETO_REQUIRE(parent.empty() || std::filesystem::is_directory(parent, ec),
              "cannot create database '{}': folder '{}' does not exist", path, parent.string());
  try {
    db_ = std::make_unique<SQLite::Database>(path, SQLite::OPEN_READWRITE | SQLite::OPEN_CREATE);
    db_->setBusyTimeout(10000);
    // One writer at a time: an advisory lock on the file itself (independent of SQLite's own
    // locks), released by the kernel when the process ends, even by kill -9.
    lock_fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    ETO_REQUIRE(lock_fd_ >= 0, "cannot open database '{}': {}", path, std::strerror(errno));
    if (::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
      ::close(lock_fd_);
      lock_fd_ = -1;
      throw InvalidInput(fmt::format(
          "database '{}' is in use by another eto process: wait for it to finish, or give "
          "another database",
          path));
    }
    std::vector<std::string> tables;
    SQLite::Statement q(*db_, "SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name");
    while (q.executeStep()) tables.push_back(q.getColumn(0).getString());
    const bool ours = std::find(tables.begin(), tables.end(), "eto_meta") != tables.end();
    ETO_REQUIRE(tables.empty() || ours || adopt_foreign,
                "database '{}' was not made by eto (it holds the tables {}): eto would rewrite "
                "them; give a new database file, or --force to add eto's tables to it",
                path, fmt::join(tables, ", "));
    // Adopted: COLMAP's tables are made anew (eto rewrites them anyway; another program's
    // tables of the same names may have other columns).
    if (!tables.empty() && !ours)
      db_->exec(
          "DROP TABLE IF EXISTS cameras; DROP TABLE IF EXISTS images; DROP TABLE IF EXISTS "
          "keypoints; DROP TABLE IF EXISTS descriptors; DROP TABLE IF EXISTS matches; DROP "
          "TABLE IF EXISTS two_view_geometries;");
    // WAL: a commit is durable and a killed writer never corrupts the file.
    db_->exec("PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL;");
    SQLite::Transaction t(*db_);
    db_->exec(kColmapSchema);
    db_->exec(kEtoSchema);
    t.commit();
  } catch (const SQLite::Exception& e) {
    Release();
    throw InvalidInput(
        fmt::format("cannot use '{}' as a match database: {} (is it an SQLite file, and writable?)",
                    path, e.what()));
  } catch (...) {
    Release();
    throw;
  }
}

void MatchDatabase::Release() {
  db_.reset();
  if (lock_fd_ >= 0) ::close(lock_fd_);
  lock_fd_ = -1;
}

MatchDatabase::~MatchDatabase() { Release(); }

std::string MatchDatabase::Matcher() const {
  SQLite::Statement q(*db_, "SELECT value FROM eto_meta WHERE key = 'matcher'");
  return q.executeStep() ? q.getColumn(0).getString() : std::string();
}

void MatchDatabase::CheckMatcher(const std::string& signature) {
  const std::string stored = Matcher();
  if (stored.empty()) {
    SQLite::Statement q(*db_, "INSERT INTO eto_meta (key, value) VALUES ('matcher', ?)");
    q.bind(1, signature);
    q.exec();
    return;
  }
  ETO_REQUIRE(stored == signature,
              "database '{}' holds matches made by [{}], not by [{}]: use the same options to "
              "resume, or another --out for a new run",
              path_, stored, signature);
}

void MatchDatabase::AddImage(const StoredImage& image) {
  SQLite::Statement q(*db_,
                      "INSERT OR REPLACE INTO eto_images (name, width, height) VALUES (?, ?, ?)");
  q.bind(1, image.name);
  q.bind(2, image.width);
  q.bind(3, image.height);
  q.exec();
}

std::vector<StoredImage> MatchDatabase::Images() const {
  SQLite::Statement q(*db_, "SELECT name, width, height FROM eto_images ORDER BY name");
  std::vector<StoredImage> out;
  while (q.executeStep())
    out.push_back({q.getColumn(0).getString(), q.getColumn(1).getInt(), q.getColumn(2).getInt()});
  return out;
}

void MatchDatabase::AddPair(const ImagePair& pair, const Matches& matches) {
  const std::string blob = EncodeMatches(matches);
  SQLite::Transaction t(*db_);
  SQLite::Statement q(*db_,
                      "INSERT OR REPLACE INTO eto_pairs (name0, name1, rows, data) "
                      "VALUES (?, ?, ?, ?)");
  q.bind(1, pair.name0);
  q.bind(2, pair.name1);
  q.bind(3, static_cast<int64_t>(matches.size()));
  q.bind(4, blob.data(), static_cast<int>(blob.size()));
  q.exec();
  t.commit();
}

std::set<std::pair<std::string, std::string>> MatchDatabase::StoredPairs() const {
  SQLite::Statement q(*db_, "SELECT name0, name1 FROM eto_pairs");
  std::set<std::pair<std::string, std::string>> out;
  while (q.executeStep()) out.emplace(q.getColumn(0).getString(), q.getColumn(1).getString());
  return out;
}

size_t MatchDatabase::PairCount() const {
  return static_cast<size_t>(db_->execAndGet("SELECT COUNT(*) FROM eto_pairs").getInt64());
}

void MatchDatabase::ForEachPair(
    const std::function<void(const ImagePair&, const Matches&)>& visit) const {
  SQLite::Statement q(*db_, "SELECT name0, name1, rows, data FROM eto_pairs ORDER BY name0, name1");
  ForEachRow(q, visit);
}

void MatchDatabase::ForEachPairOf(
    const std::string& name,
    const std::function<void(const ImagePair&, const Matches&)>& visit) const {
  SQLite::Statement q(*db_,
                      "SELECT name0, name1, rows, data FROM eto_pairs WHERE name0 = ?1 "
                      "UNION ALL SELECT name0, name1, rows, data FROM eto_pairs WHERE name1 = ?1 "
                      "ORDER BY name0, name1");
  q.bind(1, name);
  ForEachRow(q, visit);
}

void MatchDatabase::MergeFrom(const std::string& other_path) {
  std::error_code ec;
  ETO_REQUIRE(std::filesystem::is_regular_file(other_path, ec), "database '{}' does not exist",
              other_path);
  try {
    // Attached, the input is only read (opening it as a MatchDatabase would write its schema).
    SQLite::Statement attach(*db_, "ATTACH DATABASE ? AS other");
    attach.bind(1, other_path);
    attach.exec();
    SQLite::Statement matcher(*db_, "SELECT value FROM other.eto_meta WHERE key = 'matcher'");
    if (matcher.executeStep()) CheckMatcher(matcher.getColumn(0).getString());
    matcher.reset();
    {
      SQLite::Transaction t(*db_);
      db_->exec("INSERT OR REPLACE INTO eto_images SELECT * FROM other.eto_images");
      db_->exec("INSERT OR IGNORE INTO eto_pairs SELECT * FROM other.eto_pairs");
      t.commit();
    }
    db_->exec("DETACH DATABASE other");
  } catch (const SQLite::Exception& e) {
    throw InvalidInput(fmt::format("cannot merge '{}': {}", other_path, e.what()));
  }
}

}  // namespace eto::batch
