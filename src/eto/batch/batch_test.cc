// Batch matching: pair lists and shards, the database, resuming after kill -9, merging
// shards, COLMAP tables read back and reconstructed by the real `colmap mapper`.
#include <SQLiteCpp/SQLiteCpp.h>
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>
#include <regex>
#include <set>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <thread>

#include "eto/batch/colmap_export.h"
#include "eto/batch/colmap_schema.h"
#include "eto/batch/match_database.h"
#include "eto/batch/match_pairs.h"
#include "eto/batch/pair_list.h"
#include "eto/batch/track_graph.h"
#include "eto/io/image_io.h"
#include "eto/testing/cli_run.h"
#include "eto/testing/mutate.h"
#include "eto/testing/scene.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"
#include "eto/util/runtime.h"

namespace eto::batch {
namespace {

namespace fs = std::filesystem;
using testing::RunEto;
using testing::RunShell;

std::vector<std::string> Names(int n) {
  std::vector<std::string> v;
  for (int i = 0; i < n; ++i) v.push_back(fmt::format("img{:02d}.png", i));
  return v;
}

TEST(PairList, ExhaustiveSequentialAndFile) {
  const auto names = Names(5);
  EXPECT_EQ(ExhaustivePairs(names).size(), 10u);
  const auto seq = SequentialPairs(names, 2);
  ASSERT_EQ(seq.size(), 7u);  // 2 + 2 + 2 + 1
  EXPECT_EQ(seq[0], (ImagePair{"img00.png", "img01.png"}));
  EXPECT_THROW(SequentialPairs(names, 0), InvalidInput);

  const std::string dir = testing::ScratchDir();
  WriteFileAtomic(
      dir + "/p.txt",
      "# comment\nimg00.png img01.png 0 0\n\nimg01.png img00.png\nimg02.png img04.png\n");
  const auto listed = ReadPairList(dir + "/p.txt", names);
  ASSERT_EQ(listed.size(), 2u);  // the reversed duplicate is dropped
  EXPECT_EQ(listed[1], (ImagePair{"img02.png", "img04.png"}));
  // A byte-order mark (some editors write one) is not part of the first name.
  WriteFileAtomic(dir + "/bom.txt", "\xEF\xBB\xBFimg00.png img01.png\n");
  EXPECT_EQ(ReadPairList(dir + "/bom.txt", names).at(0), (ImagePair{"img00.png", "img01.png"}));
  for (const std::string bad : {"img00.png\n", "img00.png nope.png\n", "img03.png img03.png\n"}) {
    WriteFileAtomic(dir + "/bad.txt", "img00.png img01.png\n" + bad);
    try {
      ReadPairList(dir + "/bad.txt", names);
      ADD_FAILURE() << "accepted " << bad;
    } catch (const InvalidInput& e) {
      EXPECT_NE(std::string(e.what()).find("bad.txt:2"), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(ReadPairList(dir + "/missing.txt", names), InvalidInput);
}

TEST(PairList, SurvivesMutatedFiles) {
  const auto names = Names(5);
  const std::string dir = testing::ScratchDir();
  std::mt19937 rng(3);
  for (int i = 0; i < 2000; ++i) {
    WriteFileAtomic(dir + "/p.txt",
                    testing::Mutate("img00.png img01.png\n# x\nimg02.png img03.png 1 2\n", rng));
    try {
      for (const auto& p : ReadPairList(dir + "/p.txt", names)) ASSERT_NE(p.name0, p.name1);
    } catch (const InvalidInput& e) {
      ASSERT_NE(std::string(e.what()).find("p.txt"), std::string::npos) << e.what();
    }
  }
}

TEST(PairList, ShardsPartitionThePairs) {
  const auto pairs = ExhaustivePairs(Names(20));
  size_t total = 0;
  std::set<std::pair<std::string, std::string>> seen;
  for (int i = 1; i <= 3; ++i) {
    const auto part = SelectShard(pairs, Shard::Parse(fmt::format("{}/3", i)));
    EXPECT_GT(part.size(), pairs.size() / 6);  // roughly balanced
    total += part.size();
    for (const auto& p : part) seen.insert({p.name0, p.name1});
  }
  EXPECT_EQ(total, pairs.size());
  EXPECT_EQ(seen.size(), pairs.size());
  // Membership does not depend on the pair's orientation.
  const Shard s = Shard::Parse("2/3");
  for (const auto& p : pairs) EXPECT_EQ(s.Contains(p), s.Contains({p.name1, p.name0}));
  for (const char* bad : {"0/3", "4/3", "1", "a/b", "1/0", "1/2x"})
    EXPECT_THROW(Shard::Parse(bad), InvalidInput) << bad;
}

TEST(KeypointMerger, MergesWithinTheRadiusOnly) {
  KeypointMerger m(2.0);
  EXPECT_EQ(m.Add({10, 10}), 0u);
  EXPECT_EQ(m.Add({11.5f, 10.5f}), 0u);  // within 2 px of keypoint 0
  EXPECT_EQ(m.Add({13, 10}), 1u);        // 3 px away: a new keypoint
  EXPECT_EQ(m.Add({12.4f, 10}), 1u);     // nearer to keypoint 1
  EXPECT_EQ(m.Add({-5, -5}), 2u);
  EXPECT_EQ(m.keypoints().size(), 3u);
  EXPECT_EQ(m.keypoints()[0], cv::Point2f(10, 10));  // keypoints stay where they started
  KeypointMerger exact(0.0);
  EXPECT_EQ(exact.Add({1, 1}), 0u);
  EXPECT_EQ(exact.Add({1, 1}), 0u);
  EXPECT_EQ(exact.Add({1.01f, 1}), 1u);
}

Matches SomeMatches(int n, float dx) {
  Matches m;
  for (int i = 0; i < n; ++i)
    m.Add({10.f + 7 * i, 20.f + (i * 37) % 200}, {10.f + 7 * i + dx, 20.f + (i * 37) % 200},
          0.5f + 0.01f * i);
  return m;
}

TEST(MatchDatabase, StoresPairsAndRefusesAnotherMatcher) {
  const std::string dir = testing::ScratchDir();
  {
    MatchDatabase db(dir + "/m.db");
    db.CheckMatcher("method=sift");
    db.AddImage({"a.png", 640, 480});
    db.AddImage({"b.png", 320, 240});
    db.AddPair({"a.png", "b.png"}, SomeMatches(30, 4.f));
  }
  MatchDatabase db(dir + "/m.db");
  EXPECT_NO_THROW(db.CheckMatcher("method=sift"));
  EXPECT_THROW(db.CheckMatcher("method=orb"), InvalidInput);
  ASSERT_EQ(db.PairCount(), 1u);
  db.ForEachPair([&](const ImagePair& p, const Matches& m) {
    EXPECT_EQ(p.name1, "b.png");
    const Matches want = SomeMatches(30, 4.f);
    EXPECT_EQ(m.keypoints1, want.keypoints1);
    EXPECT_EQ(m.confidence, want.confidence);
  });
  EXPECT_EQ(db.Images()[1].width, 320);
  WriteFileAtomic(dir + "/junk.db", std::string(5000, 'j'));
  EXPECT_THROW(MatchDatabase(dir + "/junk.db"), InvalidInput);
  EXPECT_THROW(MatchDatabase(dir + "/no/such/folder/x.db"), InvalidInput);
  EXPECT_THROW(DecodeMatches("abc", 3, 1), InvalidInput);
}

TEST(ColmapExport, TablesFollowColmapsConventions) {
  const std::string dir = testing::ScratchDir();
  MatchDatabase db(dir + "/m.db");
  db.AddImage({"a.png", 640, 480});
  db.AddImage({"b.png", 640, 480});
  db.AddImage({"c.png", 640, 480});
  // A pure translation (consistent with a fundamental matrix), stored as (c, a) to test the
  // swap into COLMAP's id order, with one duplicate target that must not survive.
  Matches m = SomeMatches(40, 5.f);
  m.Add({500, 400}, m.keypoints1[0] + cv::Point2f(0.5f, 0), 0.1f);
  db.AddPair({"c.png", "a.png"}, m);
  db.AddPair({"a.png", "b.png"}, SomeMatches(40, 5.f));
  ColmapOptions o;
  const ColmapSummary s = WriteColmapTables(db, o);
  EXPECT_EQ(s.images, 3u);
  EXPECT_EQ(s.pairs, 2u);
  EXPECT_EQ(s.verified_pairs, 2u);
  // Image a's keypoints: the sources of (a, b) and the targets of (c, a) lie 5 px apart, so
  // they stay apart: 40 + 40 (+ the duplicate target merged into its neighbour).
  SQLite::Database sql(dir + "/m.db");
  EXPECT_EQ(sql.execAndGet("SELECT rows FROM keypoints WHERE image_id = 1").getInt(), 80);
  {  // (statements in a scope: an unfinished one would pin the reader's snapshot)
    SQLite::Statement kp(sql, "SELECT data FROM keypoints WHERE image_id = 3");
    ASSERT_TRUE(kp.executeStep());
    const float* xy = static_cast<const float*>(kp.getColumn(0).getBlob());
    EXPECT_FLOAT_EQ(xy[0], 10.5f);  // eto's (10, 20) is COLMAP's (10.5, 20.5)
    EXPECT_FLOAT_EQ(xy[1], 20.5f);
    // Pair (a=1, c=3): id 1 * 2147483647 + 3, first column indexes image 1 (a).
    SQLite::Statement mt(sql, "SELECT pair_id, rows, data FROM matches ORDER BY pair_id");
    ASSERT_TRUE(mt.executeStep());
    EXPECT_EQ(mt.getColumn(0).getInt64(), ColmapPairId(1, 2));
    ASSERT_TRUE(mt.executeStep());
    EXPECT_EQ(mt.getColumn(0).getInt64(), int64_t{2147483647} + 3);
    EXPECT_EQ(mt.getColumn(1).getInt(), 40);  // one-to-one: the duplicate target is dropped
    SQLite::Statement tv(sql, "SELECT rows, config, length(F) FROM two_view_geometries");
    while (tv.executeStep()) {
      EXPECT_GE(tv.getColumn(0).getInt(), 35);
      EXPECT_EQ(tv.getColumn(1).getInt(), kColmapUncalibrated);
      EXPECT_EQ(tv.getColumn(2).getInt(), 72);
    }
  }
  EXPECT_EQ(sql.execAndGet("SELECT COUNT(*) FROM cameras").getInt(), 3);
  // Idempotent: a second write gives the same tables.
  const ColmapSummary again = WriteColmapTables(db, o);
  EXPECT_EQ(again.keypoints, s.keypoints);
  o.single_camera = true;
  WriteColmapTables(db, o);
  EXPECT_EQ(sql.execAndGet("SELECT COUNT(*) FROM cameras").getInt(), 1);
  db.AddImage({"d.png", 320, 240});
  EXPECT_THROW(WriteColmapTables(db, o), InvalidInput);
}

// What a pair on two unrelated images looks like to the verification: one coherent patch (here
// 60 matches under one translation, all fundamental-matrix inliers) among many matches that
// follow no geometry. COLMAP's 15 inliers accept it; the ratio (60-70 of 560, < 13 %) and
// eto's 64 inliers each refuse it. A related pair (the patch alone) still verifies.
TEST(ColmapExport, VerificationRefusesChanceGeometry) {
  EXPECT_EQ(MinInliers("method=eto resize=max:1600 dtype=f32"), 64);
  EXPECT_EQ(MinInliers("method=sift resize=max:1600"), 15);
  EXPECT_EQ(MinInliers(""), 15);
  EXPECT_EQ(MaxKeypoints("method=eto resize=max:1600 dtype=f32"), 2000);
  EXPECT_EQ(MaxKeypoints("method=sift resize=max:1600"), 0);
  EXPECT_EQ(MaxPairMatches("method=eto resize=max:1600 dtype=f32"), 128);
  EXPECT_EQ(MaxPairMatches("method=sift resize=max:1600"), 0);
  const std::string dir = testing::ScratchDir();
  MatchDatabase db(dir + "/m.db");
  db.AddImage({"a.png", 640, 480});
  db.AddImage({"b.png", 640, 480});
  db.AddImage({"c.png", 640, 480});
  Matches chance = SomeMatches(60, 5.f);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> x(0, 639), y(0, 479);
  for (int i = 0; i < 500; ++i) chance.Add({x(rng), y(rng)}, {x(rng), y(rng)}, 0.4f);
  db.AddPair({"a.png", "b.png"}, chance);
  db.AddPair({"a.png", "c.png"}, SomeMatches(80, 3.f));
  const auto verified = [&](const ColmapOptions& o) {
    const ColmapSummary s = WriteColmapTables(db, o);
    SQLite::Database sql(dir + "/m.db");
    std::set<int64_t> ids;
    SQLite::Statement q(sql, "SELECT pair_id FROM two_view_geometries WHERE rows > 0");
    while (q.executeStep()) ids.insert(q.getColumn(0).getInt64());
    EXPECT_EQ(ids.size(), s.verified_pairs);
    return ids;
  };
  ColmapOptions colmap;  // COLMAP's own rule
  colmap.min_inliers = 15;
  colmap.min_inlier_ratio = 0;
  EXPECT_EQ(verified(colmap), (std::set<int64_t>{ColmapPairId(1, 2), ColmapPairId(1, 3)}));
  ColmapOptions o;  // defaults: 15 % of the matches
  EXPECT_EQ(verified(o), (std::set<int64_t>{ColmapPairId(1, 3)}));
  ColmapOptions many;  // eto's own count, without the ratio
  many.min_inliers = 64;
  many.min_inlier_ratio = 0;
  EXPECT_EQ(verified(many), (std::set<int64_t>{ColmapPairId(1, 3)}));
  o.min_inlier_ratio = 1.5;
  EXPECT_THROW(o.Check(), InvalidInput);
}
// Verification runs on all threads a batch of pairs at a time: 66 pairs of noisy matches (a
// third of them outliers) give the same two_view_geometries on one thread and on two, which
// keep the true matches and leave out the outliers.
TEST(ColmapExport, VerificationOnThreadsEqualsOneThread) {
  const std::string dir = testing::ScratchDir();
  MatchDatabase db(dir + "/m.db");
  std::vector<std::string> names;
  for (int i = 0; i < 12; ++i) {
    names.push_back(fmt::format("{:02d}.png", i));
    db.AddImage({names.back(), 640, 480});
  }
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> x(0, 600), y(0, 440), noise(-0.7f, 0.7f);
  for (int i = 0; i < 12; ++i)
    for (int j = i + 1; j < 12; ++j) {
      Matches m;
      for (int k = 0; k < 150; ++k) {
        const cv::Point2f p(x(rng), y(rng));
        const cv::Point2f q = k % 3 == 0 ? cv::Point2f(x(rng), y(rng))
                                         : p + cv::Point2f(3.f * (j - i) + noise(rng), noise(rng));
        m.Add(p, q, 0.2f + 0.005f * k);
      }
      db.AddPair({names[i], names[j]}, m);
    }
  const auto tables = [&](int threads) {
    SetNumThreads(threads);
    const ColmapSummary s = WriteColmapTables(db, ColmapOptions());
    EXPECT_EQ(s.pairs, 66u);
    EXPECT_EQ(s.verified_pairs, 66u);
    std::vector<std::string> rows;
    SQLite::Database sql(dir + "/m.db");
    SQLite::Statement q(sql,
                        "SELECT pair_id, data, F, rows FROM two_view_geometries ORDER BY pair_id");
    while (q.executeStep()) {
      // 100 true matches of 150 (a few lost to keypoints merged within 2 px), and of the 50
      // outliers the few within 4 px of the epipolar line of an F that the planar motion
      // leaves free to turn.
      EXPECT_GE(q.getColumn(3).getInt(), 90);
      EXPECT_LE(q.getColumn(3).getInt(), 110);
      rows.push_back(q.getColumn(0).getString() + ":" + q.getColumn(1).getString() + ":" +
                     q.getColumn(2).getString());
    }
    return rows;
  };
  const int threads = NumThreads();
  const auto one = tables(1);
  const auto two = tables(2);
  SetNumThreads(threads);
  EXPECT_EQ(one, two);
}

// Tracks: a chain a-b-c-d of one track holds one keypoint of each image; a match that brings a
// second keypoint of a into it makes it inconsistent, and only that image's keypoints are
// conflicted.
TEST(TrackGraph, MarksTheKeypointsOfAnImageATrackHoldsTwice) {
  TrackGraph g({3, 2, 2, 2});
  g.Join(0, 0, 1, 0);
  g.Join(1, 0, 2, 0);
  g.Join(2, 0, 3, 0);
  g.Join(3, 0, 0, 2);  // a's keypoint 2 joins the track of a's keypoint 0
  g.Join(0, 1, 1, 1);  // a consistent two-image track
  const TrackCounts c = g.Analyse();
  EXPECT_EQ(c.tracks, 2u);
  EXPECT_EQ(c.inconsistent, 1u);
  EXPECT_EQ(c.nodes, 7u);
  EXPECT_EQ(c.conflicted, 2u);
  EXPECT_TRUE(g.Conflicted(0, 0));
  EXPECT_TRUE(g.Conflicted(0, 2));
  for (auto [image, k] : {std::pair<size_t, uint32_t>{0, 1}, {1, 0}, {1, 1}, {2, 0}, {3, 0}})
    EXPECT_FALSE(g.Conflicted(image, k)) << image << " " << k;
  EXPECT_EQ(g.Length(0, 0), 5u);
  EXPECT_EQ(g.Length(3, 0), 5u);
  EXPECT_EQ(g.Length(0, 1), 2u);
  EXPECT_EQ(g.Length(2, 1), 0u);  // on no track
  EXPECT_THROW(g.Join(4, 0, 0, 0), InvalidInput);
  EXPECT_THROW(g.Join(0, 3, 1, 0), InvalidInput);
}

// Four images under horizontal translations (every match an inlier). Pairs (a, b), (b, c),
// (a, c), (c, d) follow 40 points through all four; (a, d) holds 40 other points and one match
// from another keypoint of a to d's end of the first point's track, which then holds a twice.
// Split (the default), that track loses a's two keypoints' matches (3 of them) and every
// track left is consistent; kept whole, two_view_geometries holds every inlier.
TEST(ColmapExport, SplitsTheTracksThatHoldAnImageTwice) {
  const std::string dir = testing::ScratchDir();
  MatchDatabase db(dir + "/m.db");
  for (const char* name : {"a.png", "b.png", "c.png", "d.png"}) db.AddImage({name, 640, 480});
  const auto shifted = [](float from, float to, float dy) {
    Matches m;
    for (int i = 0; i < 40; ++i) {
      const float x = 10.f + 7 * i, y = 20.f + (i * 37) % 200 + dy;
      m.Add({x + from, y}, {x + to, y}, 0.5f + 0.01f * i);
    }
    return m;
  };
  db.AddPair({"a.png", "b.png"}, shifted(0, 5, 0));
  db.AddPair({"b.png", "c.png"}, shifted(5, 10, 0));
  db.AddPair({"a.png", "c.png"}, shifted(0, 10, 0));
  db.AddPair({"c.png", "d.png"}, shifted(10, 15, 0));
  Matches other = shifted(0, 15, 250);
  // A keypoint of a 2.5 px from the first point's (beyond the merge radius), matched to d's end
  // of that point's track: within the verification threshold of the translation.
  other.Add({12.5f, 20}, {25, 20}, 0.9f);
  db.AddPair({"a.png", "d.png"}, other);
  ColmapOptions o;
  o.min_inliers = 15;
  ASSERT_TRUE(o.split_inconsistent_tracks);
  const ColmapSummary split = WriteColmapTables(db, o);
  o.split_inconsistent_tracks = false;
  const ColmapSummary whole = WriteColmapTables(db, o);
  EXPECT_EQ(whole.verified_pairs, 5u);
  EXPECT_EQ(whole.verified_matches, 201u);
  EXPECT_EQ(whole.split_matches, 0u);
  for (const ColmapSummary& s : {split, whole}) {
    EXPECT_EQ(s.tracks.tracks, 80u);
    EXPECT_EQ(s.tracks.inconsistent, 1u);
    EXPECT_EQ(s.tracks.conflicted, 2u);
  }
  EXPECT_EQ(split.split_matches, 3u);
  EXPECT_EQ(split.verified_matches, whole.verified_matches - 3);
  EXPECT_EQ(split.verified_pairs, 5u);

  // The split tables, read back: no track holds an image twice.
  o.split_inconsistent_tracks = true;
  WriteColmapTables(db, o);
  SQLite::Database sql(dir + "/m.db");
  std::vector<uint32_t> keypoints;
  {
    SQLite::Statement q(sql, "SELECT rows FROM keypoints ORDER BY image_id");
    while (q.executeStep()) keypoints.push_back(static_cast<uint32_t>(q.getColumn(0).getInt()));
  }
  TrackGraph g(keypoints);
  size_t matches = 0;
  SQLite::Statement q(sql, "SELECT pair_id, rows, data FROM two_view_geometries");
  while (q.executeStep()) {
    const auto [id0, id1] = ColmapPairImages(q.getColumn(0).getInt64());
    const auto* m = static_cast<const uint32_t*>(q.getColumn(2).getBlob());
    for (int i = 0; i < q.getColumn(1).getInt(); ++i, ++matches)
      g.Join(static_cast<size_t>(id0 - 1), m[2 * i], static_cast<size_t>(id1 - 1), m[2 * i + 1]);
  }
  EXPECT_EQ(matches, split.verified_matches);
  EXPECT_EQ(g.Analyse().inconsistent, 0u);
}

// The per-pair budget keeps the long tracks whole: (a, b) holds 100 matches in 25 clusters of
// four, and (b, c) carries the least confident point of each cluster on to c. With at most 50
// matches a pair, (a, b) keeps 50, among them all 25 three-image tracks (each its cell's
// longest; by confidence alone none would be kept first); (b, c), under the budget, stays whole.
TEST(ColmapExport, PairBudgetKeepsTheLongTracks) {
  const std::string dir = testing::ScratchDir();
  MatchDatabase db(dir + "/m.db");
  for (const char* name : {"a.png", "b.png", "c.png"}) db.AddImage({name, 640, 480});
  const cv::Point2f offsets[] = {{0, 0}, {3, 0}, {0, 3}, {3, 3}};  // the last: the long track
  Matches ab, bc;
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j)
      for (int k = 0; k < 4; ++k) {
        const cv::Point2f p = cv::Point2f(60.f + 120 * i, 50.f + 90 * j) + offsets[k];
        ab.Add(p, p + cv::Point2f(5, 0), k == 3 ? 0.3f : 0.5f + 0.1f * k);
        if (k == 3) bc.Add(p + cv::Point2f(5, 0), p + cv::Point2f(10, 0), 0.8f);
      }
  db.AddPair({"a.png", "b.png"}, ab);
  db.AddPair({"b.png", "c.png"}, bc);
  ColmapOptions o;
  o.min_inliers = 16;
  o.max_pair_matches = 0;
  const ColmapSummary all = WriteColmapTables(db, o);
  EXPECT_EQ(all.verified_matches, 125u);
  EXPECT_EQ(all.capped_matches, 0u);
  o.max_pair_matches = 50;
  const ColmapSummary capped = WriteColmapTables(db, o);
  EXPECT_EQ(capped.max_pair_matches, 50);
  EXPECT_EQ(capped.capped_matches, 50u);
  EXPECT_EQ(capped.verified_matches, 75u);
  EXPECT_EQ(capped.verified_pairs, 2u);

  SQLite::Database sql(dir + "/m.db");
  SQLite::Statement kp(sql, "SELECT data FROM keypoints WHERE image_id = 1");
  ASSERT_TRUE(kp.executeStep());
  const auto* xy = static_cast<const float*>(kp.getColumn(0).getBlob());
  SQLite::Statement q(sql, "SELECT pair_id, rows, data FROM two_view_geometries");
  while (q.executeStep()) {
    const auto* m = static_cast<const uint32_t*>(q.getColumn(2).getBlob());
    const int rows = q.getColumn(1).getInt();
    if (q.getColumn(0).getInt64() != ColmapPairId(1, 2)) {
      EXPECT_EQ(rows, 25);  // (b, c)
      continue;
    }
    ASSERT_EQ(rows, 50);
    int long_tracks = 0;
    for (int r = 0; r < rows; ++r) {
      const float x = xy[2 * m[2 * r]] - static_cast<float>(kColmapPixelOffset);
      const float y = xy[2 * m[2 * r] + 1] - static_cast<float>(kColmapPixelOffset);
      long_tracks += std::fmod(x - 60.f, 120.f) == 3.f && std::fmod(y - 50.f, 90.f) == 3.f;
    }
    EXPECT_EQ(long_tracks, 25);
  }
  o.max_pair_matches = 8;
  EXPECT_THROW(o.Check(), InvalidInput);
}

// The keypoint budget keeps exactly the budget, spread over the image even when the best
// scores crowd into one corner, the best of each cell first; kept ids follow the old order.
TEST(SelectKeypoints, KeepsTheBudgetSpreadOverTheImageBestFirst) {
  const cv::Size size(640, 480);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> x(0, 639.99f), y(0, 479.99f);
  std::vector<cv::Point2f> points;
  std::vector<double> score;
  for (int i = 0; i < 20000; ++i) {
    points.push_back({x(rng), y(rng)});
    // The top-left quarter scores 10x: a ranking alone would keep it only.
    const bool corner = points.back().x < 320 && points.back().y < 240;
    score.push_back((corner ? 10.0 : 1.0) * (1 + (i % 97) / 97.0));
  }
  const auto ids = SelectKeypoints(points, score, size, 2000);
  std::vector<int> per_quarter(4, 0);
  uint32_t next = 0;
  for (size_t k = 0; k < ids.size(); ++k) {
    if (ids[k] == kDroppedKeypoint) continue;
    EXPECT_EQ(ids[k], next++);
    ++per_quarter[(points[k].x >= 320) + 2 * (points[k].y >= 240)];
  }
  EXPECT_EQ(next, 2000u);
  for (int q = 0; q < 4; ++q) {
    EXPECT_GT(per_quarter[q], 400) << "quarter " << q;
    EXPECT_LT(per_quarter[q], 600) << "quarter " << q;
  }
  // Within a ~11 px cell holding several keypoints, the kept one scores highest.
  const double side = std::sqrt(640.0 * 480 / 2000);
  std::map<std::pair<int, int>, std::pair<double, double>> best_kept_dropped;
  for (size_t k = 0; k < ids.size(); ++k) {
    auto& [kept, dropped] = best_kept_dropped[{static_cast<int>(points[k].x / side),
                                               static_cast<int>(points[k].y / side)}];
    (ids[k] == kDroppedKeypoint ? dropped : kept) =
        std::max(ids[k] == kDroppedKeypoint ? dropped : kept, score[k]);
  }
  for (const auto& [cell, kd] : best_kept_dropped)
    if (kd.first > 0) EXPECT_GE(kd.first, kd.second);
  // No budget, or not more keypoints than it: everything, unchanged.
  for (const int budget : {0, 20000}) {
    const auto all = SelectKeypoints(points, score, size, budget);
    for (size_t k = 0; k < all.size(); ++k) ASSERT_EQ(all[k], k);
  }
}

// With a keypoint budget, each image holds at most the budget, every match row names a kept
// keypoint, and a pair of consistent matches still verifies.
TEST(ColmapExport, KeypointBudgetBoundsEveryImage) {
  const std::string dir = testing::ScratchDir();
  MatchDatabase db(dir + "/m.db");
  for (const char* name : {"a.png", "b.png", "c.png"}) db.AddImage({name, 640, 480});
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> x(0, 600), y(0, 440), c(0.2f, 1.f);
  const auto shifted = [&](float dx) {
    Matches m;
    for (int i = 0; i < 3000; ++i) {
      const cv::Point2f p(x(rng), y(rng));
      m.Add(p, p + cv::Point2f(dx, 3), c(rng));
    }
    return m;
  };
  db.AddPair({"a.png", "b.png"}, shifted(8));
  db.AddPair({"b.png", "c.png"}, shifted(-5));
  db.AddPair({"a.png", "c.png"}, shifted(2));
  ColmapOptions o;
  o.max_keypoints = 1000;
  const ColmapSummary s = WriteColmapTables(db, o);
  EXPECT_EQ(s.keypoints, 3000u);
  EXPECT_EQ(s.verified_pairs, 3u);
  SQLite::Database sql(dir + "/m.db");
  std::map<int64_t, int> count;
  {
    SQLite::Statement kp(sql, "SELECT image_id, rows FROM keypoints");
    while (kp.executeStep()) count[kp.getColumn(0).getInt64()] = kp.getColumn(1).getInt();
  }
  for (const auto& [id, n] : count) EXPECT_EQ(n, 1000) << "image " << id;
  SQLite::Statement mt(sql, "SELECT pair_id, rows, data FROM matches");
  while (mt.executeStep()) {
    const int64_t pair_id = mt.getColumn(0).getInt64();
    const int64_t id1 = pair_id / 2147483647, id2 = pair_id % 2147483647;
    const int rows = mt.getColumn(1).getInt();
    EXPECT_GT(rows, 100);
    const auto* ids = static_cast<const uint32_t*>(mt.getColumn(2).getBlob());
    for (int r = 0; r < rows; ++r) {
      ASSERT_LT(ids[2 * r], static_cast<uint32_t>(count[id1]));
      ASSERT_LT(ids[2 * r + 1], static_cast<uint32_t>(count[id2]));
    }
  }
  EXPECT_EQ(s.max_keypoints, 1000);
  // The method's own budget (no eto signature here): all keypoints, as with 0.
  o.max_keypoints = 0;
  const size_t all = WriteColmapTables(db, o).keypoints;
  EXPECT_GT(all, 9000u);
  o.max_keypoints = -1;
  EXPECT_EQ(WriteColmapTables(db, o).keypoints, all);
  o.max_keypoints = 10;
  EXPECT_THROW(o.Check(), InvalidInput);
  // A match on a dropped keypoint is never kept one-to-one.
  EXPECT_EQ(OneToOneIndices({0.9f, 0.5f, 0.7f, 0.3f}, {0, kDroppedKeypoint, 1, 2},
                            {2, 3, kDroppedKeypoint, 4}),
            (std::vector<size_t>{0, 3}));
}

// Anchored tracks on eto-like matches: image 0's points are grid points shared by its pairs,
// image 1's land anywhere (here near other grid points too).
TEST(ColmapExport, AnchoredTracksKeepWholeTracksWithinTheBudget) {
  const std::string dir = testing::ScratchDir();
  MatchDatabase db(dir + "/m.db");
  for (const char* name : {"a.png", "b.png", "c.png"}) db.AddImage({name, 640, 480});
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> noise(-0.2f, 0.2f), c(0.2f, 1.f);
  const auto from_grid = [&](cv::Point2f shift) {
    Matches m;
    for (int r = 0; r < 60; ++r)
      for (int col = 0; col < 80; ++col) {
        const cv::Point2f p(8.f * col + 4, 8.f * r + 4);
        m.Add(p, p + shift + cv::Point2f(noise(rng), noise(rng)), c(rng));
      }
    return m;
  };
  db.AddPair({"a.png", "b.png"}, from_grid({3.3f, -2.7f}));
  db.AddPair({"a.png", "c.png"}, from_grid({6.1f, 1.9f}));
  db.AddPair({"b.png", "c.png"}, from_grid({2.8f, 4.6f}));
  SQLite::Database sql(dir + "/m.db");
  const auto keypoints = [&] {
    std::map<int64_t, int> count;
    SQLite::Statement kp(sql, "SELECT image_id, rows FROM keypoints");
    while (kp.executeStep()) count[kp.getColumn(0).getInt64()] = kp.getColumn(1).getInt();
    return count;
  };
  const auto image0_ids = [&](int64_t pair_id) {  // image a's keypoints in a pair's matches
    SQLite::Statement mt(sql, "SELECT rows, data FROM matches WHERE pair_id = ?");
    mt.bind(1, pair_id);
    std::set<uint32_t> ids;
    if (!mt.executeStep()) return ids;
    const auto* rows = static_cast<const uint32_t*>(mt.getColumn(1).getBlob());
    for (int r = 0; r < mt.getColumn(0).getInt(); ++r) ids.insert(rows[2 * r]);
    return ids;
  };
  const int64_t ab = ColmapPairId(1, 2), ac = ColmapPairId(1, 3);

  ColmapOptions o;
  o.tracks = Tracks::kAnchored;
  o.merge_radius_px = 0;  // no links between anchors' tracks
  o.max_keypoints = 0;
  WriteColmapTables(db, o);
  // Nothing merged but the shared anchors: b holds its 4800 anchors and a's 4800 matches.
  EXPECT_EQ(keypoints(), (std::map<int64_t, int>{{1, 4800}, {2, 9600}, {3, 9600}}));

  o.max_keypoints = 1000;
  const ColmapSummary s = WriteColmapTables(db, o);
  EXPECT_EQ(s.verified_pairs, 3u);
  for (const auto& [id, n] : keypoints()) EXPECT_LE(n, 1000) << "image " << id;
  // a's anchors are matched in two pairs: a third of the budget. Each track stays whole: the
  // anchors a's pair with b keeps are the ones its pair with c keeps.
  const auto in_ab = image0_ids(ab), in_ac = image0_ids(ac);
  EXPECT_GT(in_ab.size(), 300u);
  EXPECT_LE(in_ab.size(), 334u);
  EXPECT_EQ(in_ab, in_ac);

  // Merged within 2 px under the same budget, each image picks its own keypoints: a's anchors
  // survive in one pair and not the other.
  o.tracks = Tracks::kMerged;
  o.merge_radius_px = 2;
  WriteColmapTables(db, o);
  EXPECT_NE(image0_ids(ab), image0_ids(ac));
}

// Anchored tracks link: a match landing within the radius of one of its image's own anchors
// joins it, so that a track runs on through that anchor's pairs.
TEST(ColmapExport, AnchoredTracksLinkThroughAnAnchorWithinTheRadius) {
  const std::string dir = testing::ScratchDir();
  MatchDatabase db(dir + "/m.db");
  for (const char* name : {"a.png", "b.png", "c.png"}) db.AddImage({name, 640, 480});
  const auto from_grid = [](cv::Point2f shift) {
    Matches m;
    for (int r = 0; r < 60; ++r)
      for (int col = 0; col < 80; ++col) {
        const cv::Point2f p(8.f * col + 4, 8.f * r + 4);
        m.Add(p, p + shift, 0.5f);
      }
    return m;
  };
  db.AddPair({"a.png", "b.png"}, from_grid({8.5f, 0.3f}));  // 0.58 px from b's next anchor
  db.AddPair({"b.png", "c.png"}, from_grid({2.8f, 4.6f}));
  ColmapOptions o;
  o.tracks = Tracks::kAnchored;
  o.max_keypoints = 0;
  SQLite::Database sql(dir + "/m.db");
  const auto b_keypoints = [&] {
    SQLite::Statement kp(sql, "SELECT rows FROM keypoints WHERE image_id = 2");
    return kp.executeStep() ? kp.getColumn(0).getInt() : -1;
  };
  const auto ids = [&](int64_t pair_id, int column) {
    SQLite::Statement mt(sql, "SELECT rows, data FROM matches WHERE pair_id = ?");
    mt.bind(1, pair_id);
    std::set<uint32_t> out;
    if (!mt.executeStep()) return out;
    const auto* rows = static_cast<const uint32_t*>(mt.getColumn(1).getBlob());
    for (int r = 0; r < mt.getColumn(0).getInt(); ++r) out.insert(rows[2 * r + column]);
    return out;
  };
  WriteColmapTables(db, o);  // anchored tracks' own radius: 1 px
  // b: its 4800 anchors; a's matches join them, but for the 60 past b's last column.
  EXPECT_EQ(b_keypoints(), 4800 + 60);
  const auto b_in_ab = ids(ColmapPairId(1, 2), 1), b_in_bc = ids(ColmapPairId(2, 3), 0);
  std::vector<uint32_t> through;
  std::set_intersection(b_in_ab.begin(), b_in_ab.end(), b_in_bc.begin(), b_in_bc.end(),
                        std::back_inserter(through));
  EXPECT_EQ(through.size(), 4800u - 60u);  // tracks a -> b -> c
  o.merge_radius_px = 0.5;                 // 0.58 px: no links
  WriteColmapTables(db, o);
  EXPECT_EQ(b_keypoints(), 9600);
}

TEST(FeatureCache, EvictsLeastRecentlyUsedWithinItsBudget) {
  const auto make = [](int side) {
    auto f = std::make_shared<ImageFeatures>();
    f->resized.image = cv::Mat(side, side, CV_8U);
    return f;
  };
  FeatureCache cache(250);
  cache.Insert("a", make(10));  // 100 bytes
  cache.Insert("b", make(10));
  EXPECT_NE(cache.Find("a"), nullptr);  // a is now the most recent
  cache.Insert("c", make(10));          // over budget: b goes
  EXPECT_EQ(cache.Find("b"), nullptr);
  EXPECT_NE(cache.Find("a"), nullptr);
  EXPECT_EQ(cache.size(), 2u);
  cache.Insert("big", make(100));  // larger than the budget: kept alone
  EXPECT_EQ(cache.size(), 1u);
  EXPECT_NE(cache.Find("big"), nullptr);
  EXPECT_EQ(cache.peak_size(), 2u);
  cache.Release("big");  // no pair needs it any more
  cache.Release("none");
  EXPECT_EQ(cache.size(), 0u);
  EXPECT_EQ(cache.bytes(), 0u);
  EXPECT_EQ(cache.Find("big"), nullptr);
}

// The eto_pairs rows of a database, for comparisons.
std::map<std::string, std::string> PairRows(const std::string& path) {
  SQLite::Database db(path);
  SQLite::Statement q(db, "SELECT name0, name1, data FROM eto_pairs");
  std::map<std::string, std::string> rows;
  while (q.executeStep()) {
    const auto blob = q.getColumn(2);
    rows[q.getColumn(0).getString() + " " + q.getColumn(1).getString()] =
        std::string(static_cast<const char*>(blob.getBlob()), blob.getBytes());
  }
  return rows;
}

class MatchPairsCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(testing::ScratchDir());
    testing::WriteMultiViewScene(*dir_ + "/images", kViews);
  }
  static void TearDownTestSuite() { delete dir_; }
  static constexpr int kViews = 6;
  static std::string* dir_;
  std::string Images() const { return *dir_ + "/images"; }
};
std::string* MatchPairsCli::dir_ = nullptr;

TEST_F(MatchPairsCli, ResumesAfterKillNineWithoutLosingOrDuplicatingPairs) {
  const std::string d = testing::ScratchDir();
  const std::string common =
      fmt::format("--threads 1 match-pairs --method sift --images {} --exhaustive", Images());
  const auto full = RunEto(fmt::format("{} --out {}/full.db", common, d));
  ASSERT_EQ(full.status, 0) << full.output;
  const auto want = PairRows(d + "/full.db");
  ASSERT_EQ(want.size(), 15u);

  // Start a run, kill -9 it as soon as some pairs are stored, then run again.
  const auto started = RunShell(
      fmt::format("{} {} --out {}/killed.db > /dev/null 2>&1 & echo $!", ETO_CLI_PATH, common, d));
  const int pid = std::stoi(started.output);
  size_t stored_at_kill = 0;
  for (int i = 0; i < 2000 && stored_at_kill == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    if (!fs::exists(d + "/killed.db")) continue;
    try {
      stored_at_kill = PairRows(d + "/killed.db").size();
    } catch (const std::exception&) {  // the schema may not be there yet
    }
  }
  ::kill(pid, SIGKILL);
  RunShell(fmt::format("while kill -0 {} 2>/dev/null; do sleep 0.01; done", pid));
  const size_t after_kill = PairRows(d + "/killed.db").size();
  EXPECT_GE(after_kill, stored_at_kill);
  const auto resumed = RunEto(fmt::format("{} --out {}/killed.db", common, d));
  ASSERT_EQ(resumed.status, 0) << resumed.output;
  EXPECT_NE(resumed.output.find(fmt::format("{} already stored", after_kill)), std::string::npos)
      << resumed.output;
  EXPECT_EQ(PairRows(d + "/killed.db"), want);
  // A different matcher on the same database is refused.
  const auto other = RunEto(fmt::format(
      "--threads 1 match-pairs --method orb --images {} --exhaustive --out {}/killed.db", Images(),
      d));
  EXPECT_EQ(other.status, 2);
  EXPECT_NE(other.output.find("use the same options"), std::string::npos) << other.output;
  // The view search redoes per-image work per view: match-pairs says so instead of ignoring it.
  const auto search = RunEto(fmt::format("{} --set view_search=on --out {}/search.db", common, d));
  EXPECT_EQ(search.status, 2);
  EXPECT_NE(search.output.find("view search"), std::string::npos) << search.output;
  // A refused run creates nothing, so the corrected run is not refused in turn.
  EXPECT_FALSE(fs::exists(d + "/search.db"));
  EXPECT_EQ(RunEto(fmt::format("{} --out {}/search.db", common, d)).status, 0);
}

// match-pairs and merge never take over a database eto did not make, never share one with a
// running eto, and a failed merge leaves its output as it was.
TEST_F(MatchPairsCli, ForeignBusyAndFailedDatabasesAreLeftAlone) {
  const std::string d = testing::ScratchDir();
  const std::string common =
      fmt::format("--threads 1 match-pairs --method sift --images {} --sequential 1", Images());
  {
    SQLite::Database foreign(d + "/colmap.db", SQLite::OPEN_READWRITE | SQLite::OPEN_CREATE);
    foreign.exec("CREATE TABLE cameras (camera_id INTEGER); INSERT INTO cameras VALUES (7);");
  }
  auto r = RunEto(fmt::format("{} --out {}/colmap.db", common, d));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("not made by eto"), std::string::npos) << r.output;
  {
    SQLite::Database foreign(d + "/colmap.db");
    EXPECT_EQ(foreign.execAndGet("SELECT camera_id FROM cameras").getInt(), 7);
    EXPECT_FALSE(foreign.tableExists("eto_meta"));
  }
  EXPECT_EQ(RunEto(fmt::format("{} --out {}/colmap.db --force", common, d)).status, 0);
  // A database another process holds is refused with a message, then usable once released.
  ASSERT_EQ(RunEto(fmt::format("{} --out {}/a.db", common, d)).status, 0);
  const int fd = ::open((d + "/a.db").c_str(), O_RDONLY);
  ASSERT_EQ(::flock(fd, LOCK_EX), 0);
  r = RunEto(fmt::format("{} --out {}/a.db", common, d));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("in use by another eto process"), std::string::npos) << r.output;
  ::close(fd);
  EXPECT_EQ(RunEto(fmt::format("{} --out {}/a.db", common, d)).status, 0);
  // A merge with a missing or a foreign input: exit 2, the output absent or unchanged.
  ASSERT_EQ(RunEto(fmt::format("--threads 1 match-pairs --method orb --images {} --sequential 1 "
                               "--out {}/orb.db",
                               Images(), d))
                .status,
            0);
  EXPECT_EQ(RunEto(fmt::format("merge --out {0}/m.db {0}/a.db {0}/none.db", d)).status, 2);
  EXPECT_FALSE(fs::exists(d + "/m.db"));
  EXPECT_EQ(RunEto(fmt::format("merge --out {0}/m.db {0}/a.db {0}/orb.db", d)).status, 2);
  EXPECT_FALSE(fs::exists(d + "/m.db"));
  ASSERT_EQ(RunEto(fmt::format("merge --out {0}/m.db {0}/a.db", d)).status, 0);
  const auto before = PairRows(d + "/m.db");
  EXPECT_EQ(before, PairRows(d + "/a.db"));
  EXPECT_EQ(RunEto(fmt::format("merge --out {0}/m.db {0}/orb.db", d)).status, 2);
  EXPECT_EQ(PairRows(d + "/m.db"), before);
  for (const auto& e : fs::directory_iterator(d))
    EXPECT_EQ(e.path().filename().string().find(".merge"), std::string::npos) << e.path();
}

TEST_F(MatchPairsCli, ShardsMergeIntoTheSingleRunAndExport) {
  const std::string d = testing::ScratchDir();
  const std::string common =
      fmt::format("--threads 1 match-pairs --method sift --images {} --sequential 2", Images());
  const auto all = RunEto(fmt::format("{0} --out {1}/all.db --viz {1}/viz", common, d));
  ASSERT_EQ(all.status, 0) << all.output;
  // Where the time went, per pair: the method's stages, writing, the pictures.
  for (const char* stage : {"ms a pair by stage:", "detect", "database", "pictures"})
    EXPECT_NE(all.output.find(stage), std::string::npos) << stage << "\n" << all.output;
  // Each image is read once and dropped after its last pair: (0 1) (0 2) (1 2) (1 3) ... hold
  // three images at most, whatever the cache's budget.
  EXPECT_NE(all.output.find("12 hits / 6 misses, at most 3 images held"), std::string::npos)
      << all.output;
  EXPECT_GT(LoadImage(d + "/viz/view_00.png__view_01.png.png").cols,
            480);  // both images side by side
  std::string inputs;
  for (int i = 1; i <= 3; ++i) {
    const auto r = RunEto(fmt::format("{} --shard {}/3 --out {}/s{}.db", common, i, d, i));
    ASSERT_EQ(r.status, 0) << r.output;
    inputs += fmt::format(" {}/s{}.db", d, i);
  }
  const auto merged = RunEto(fmt::format("merge --out {}/merged.db{}", d, inputs));
  ASSERT_EQ(merged.status, 0) << merged.output;
  EXPECT_EQ(PairRows(d + "/merged.db"), PairRows(d + "/all.db"));
  {
    SQLite::Database a(d + "/all.db"), m(d + "/merged.db");
    EXPECT_EQ(a.execAndGet("SELECT SUM(rows) FROM keypoints").getInt64(),
              m.execAndGet("SELECT SUM(rows) FROM keypoints").getInt64());
  }
  // The plain export: one JSON object per line.
  const auto ex = RunEto(fmt::format("export-matches {0}/merged.db --out {0}/m.jsonl", d));
  ASSERT_EQ(ex.status, 0) << ex.output;
  std::istringstream lines(ReadFile(d + "/m.jsonl", "export"));
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_EQ(j["size0"][0], 480);
    EXPECT_EQ(j["num_matches"].get<size_t>(), j["matches"].size());
    ++n;
  }
  EXPECT_EQ(n, 9);  // 6 images, 2 successors each: 5 + 4
  // Bad inputs fail with a message, not a crash.
  EXPECT_EQ(RunEto(fmt::format("export-matches {0}/none.db --out {0}/x.jsonl", d)).status, 2);
  EXPECT_EQ(RunEto(fmt::format("merge --out {0}/x.db {0}/none.db", d)).status, 2);
  EXPECT_EQ(RunEto(fmt::format("{} --pairs {}/none.txt --out {}/x.db",
                               common.substr(0, common.find(" --seq")), d, d))
                .status,
            2);
  EXPECT_EQ(RunEto(fmt::format("{} --exhaustive --out {}/y.db", common, d)).status, 2);
}

// Two workers on one thread each match pairs at once, and write the database of a one-thread
// run: the same images and pairs in the same order, the same bytes.
TEST_F(MatchPairsCli, WorkersWriteTheOneThreadDatabase) {
  const std::string d = testing::ScratchDir();
  const auto rows = [](const std::string& path) {
    SQLite::Database db(path);
    std::vector<std::string> out;
    for (const char* sql : {"SELECT name, width, height FROM eto_images ORDER BY rowid",
                            "SELECT name0, name1, rows, data FROM eto_pairs ORDER BY rowid"}) {
      SQLite::Statement q(db, sql);
      while (q.executeStep()) {
        std::string row;
        for (int c = 0; c < q.getColumnCount(); ++c) {
          const auto column = q.getColumn(c);
          row += std::string(static_cast<const char*>(column.getBlob()), column.getBytes()) + "|";
        }
        out.push_back(row);
      }
    }
    return out;
  };
  const std::string common =
      fmt::format("match-pairs --images {} --sequential 3 --no-colmap", Images());
  const auto one = RunEto(fmt::format("--threads 1 {} --out {}/one.db", common, d));
  ASSERT_EQ(one.status, 0) << one.output;
  const auto two = RunEto(fmt::format("--threads 2 {} --workers 2 --out {}/two.db", common, d));
  ASSERT_EQ(two.status, 0) << two.output;
  // 6 views, 3 successors each: 12 pairs; every image extracted once.
  EXPECT_NE(two.output.find("12 matched now"), std::string::npos) << two.output;
  EXPECT_NE(two.output.find("18 hits / 6 misses"), std::string::npos) << two.output;
  const auto a = rows(d + "/one.db"), b = rows(d + "/two.db");
  EXPECT_EQ(a.size(), 6u + 12u);
  EXPECT_EQ(a, b);
  EXPECT_EQ(RunEto(fmt::format("{} --workers 0 --out {}/zero.db", common, d)).status, 2);
  // An image that cannot be read stops every worker with a message naming it; the pairs
  // before it stay stored, and the run resumes once it is fixed.
  const std::string broken = d + "/broken";
  fs::create_directories(broken);
  for (const auto& e : fs::directory_iterator(Images())) fs::copy(e.path(), broken);
  const std::string last = ListImages(broken).back();
  { std::ofstream(broken + "/" + last, std::ios::trunc) << "not an image"; }
  const std::string resume = fmt::format(
      "--threads 2 match-pairs --images {} --sequential 3 --no-colmap --workers 2 --out {}/b.db",
      broken, d);
  const auto failed = RunEto(resume);
  EXPECT_EQ(failed.status, 2) << failed.output;
  EXPECT_NE(failed.output.find(last), std::string::npos) << failed.output;
  fs::copy(Images() + "/" + last, broken + "/" + last, fs::copy_options::overwrite_existing);
  const auto resumed = RunEto(resume);
  ASSERT_EQ(resumed.status, 0) << resumed.output;
  EXPECT_EQ(PairRows(d + "/b.db"), PairRows(d + "/two.db"));
}

// match-pairs applies its batch settings (BatchSettings) on top of its preset, and the
// user's --config and --set after them; the database's matcher record says which applied.
TEST_F(MatchPairsCli, BatchSettingsGoOnTopOfThePresetBeforeTheUsersOwn) {
  const std::string d = testing::ScratchDir();
  const auto names = ListImages(Images());
  WriteFileAtomic(d + "/pairs.txt", names[0] + " " + names[1] + "\n");
  WriteFileAtomic(d + "/c.json", "{\"align.min_zncc\": 0.45}");
  // Matches into `db` with `flags`; the database's matcher record.
  const auto record = [&](const std::string& flags, const std::string& db) {
    const auto r = RunEto(fmt::format(
        "--threads 2 match-pairs --images {0} --pairs {1}/pairs.txt --out {1}/{2} --no-colmap {3}",
        Images(), d, db, flags));
    EXPECT_EQ(r.status, 0) << r.output;
    SQLite::Database sql(d + "/" + db);
    return sql.execAndGet("SELECT value FROM eto_meta WHERE key = 'matcher'").getString();
  };
  const auto zncc = [&](const std::string& flags, const std::string& db) {
    const std::string matcher = record(flags, db);
    const size_t at = matcher.find(",zncc:");
    return at == std::string::npos ? std::string("none")
                                   : matcher.substr(at + 6, matcher.find(',', at + 1) - at - 6);
  };
  EXPECT_EQ(zncc("", "a.db"), "0.6");
  EXPECT_EQ(zncc("--set align.min_zncc=0.3", "b.db"), "0.3");
  EXPECT_EQ(zncc(fmt::format("--config {}/c.json", d), "c.db"), "0.45");
  EXPECT_EQ(BatchSettings(),
            (std::vector<std::string>{"align.min_zncc=0.6", "align.keep_unaligned=false"}));
  // The unaligned matches are dropped unless the user keeps them (the databases above resume).
  const std::string dropped = record("", "a.db");
  EXPECT_NE(dropped.find(",drop_unaligned"), std::string::npos) << dropped;
  const std::string kept = record("--set align.keep_unaligned=true", "d.db");
  EXPECT_NE(kept.find(",zncc:0.6,"), std::string::npos) << kept;
  EXPECT_EQ(kept.find(",drop_unaligned"), std::string::npos) << kept;
}

TEST_F(MatchPairsCli, ColmapMapperReconstructsTheScene) {
  ASSERT_EQ(RunShell("command -v colmap").status, 0)
      << "colmap is not installed: run scripts/setup.sh --tests (as root)";
  const std::string d = testing::ScratchDir();
  const auto r = RunEto(fmt::format(
      "--threads 1 match-pairs --method sift --images {} --exhaustive --out {}/database.db "
      "--single-camera",
      Images(), d));
  ASSERT_EQ(r.status, 0) << r.output;
  fs::create_directories(d + "/sparse");
  const auto mapper = RunShell(fmt::format(
      "QT_QPA_PLATFORM=offscreen colmap mapper --database_path {0}/database.db --image_path {1} "
      "--output_path {0}/sparse --Mapper.num_threads 1",
      d, Images()));
  ASSERT_EQ(mapper.status, 0) << mapper.output;
  const auto conv = RunShell(fmt::format(
      "QT_QPA_PLATFORM=offscreen colmap model_converter --input_path {0}/sparse/0 --output_path "
      "{0}/sparse/0 --output_type TXT",
      d));
  ASSERT_EQ(conv.status, 0) << conv.output;
  // images.txt: 4 comment lines, then two lines per registered image.
  std::istringstream images(ReadFile(d + "/sparse/0/images.txt", "images.txt"));
  std::string line;
  int registered = 0, points2d_lines = 0;
  while (std::getline(images, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (++points2d_lines % 2 == 1) ++registered;
  }
  EXPECT_EQ(registered, kViews) << mapper.output;
  std::ifstream points(d + "/sparse/0/points3D.txt");
  int n3d = 0;
  while (std::getline(points, line))
    if (!line.empty() && line[0] != '#') ++n3d;
  EXPECT_GT(n3d, 100);
}

// scripts/bench-reconstruction.sh runs both pipelines (COLMAP's own, eto's match-pairs with
// a keypoint budget) into mapper models and prints one table row per side.
TEST_F(MatchPairsCli, ReconstructionBenchmarkPrintsBothPipelines) {
  ASSERT_EQ(RunShell("command -v colmap").status, 0)
      << "colmap is not installed: run scripts/setup.sh --tests (as root)";
  const std::string d = testing::ScratchDir();
  const auto r =
      RunShell(fmt::format("RUNS=1 SEEDS=1 DROP=20 THREADS=1 PAIRS=exhaustive ETO_BIN={} "
                           "ETO_FLAGS='--max-keypoints 1500' {}/scripts/bench-reconstruction.sh {} "
                           "{}/bench 2>&1",
                           ETO_CLI_PATH, ETO_SOURCE_DIR, Images(), d));
  ASSERT_EQ(r.status, 0) << r.output;
  const std::string table = ReadFile(d + "/bench/table.md", "table.md");
  // The perturbed copy holds about 80 % of the database's verified matches.
  const auto verified = [](const std::string& db) {
    return std::stol(RunShell(fmt::format("python3 -c \"import sqlite3; print(sqlite3.connect("
                                          "'{}').execute('SELECT SUM(rows) FROM "
                                          "two_view_geometries').fetchone()[0])\"",
                                          db))
                         .output);
  };
  const long all = verified(d + "/bench/eto/database.db");
  const long kept = verified(d + "/bench/eto/perturbed1.db");
  EXPECT_GT(kept, 0.7 * all);
  EXPECT_LT(kept, 0.9 * all);
  for (const char* side : {"colmap", "eto"})
    EXPECT_NE(table.find(fmt::format("| {} | seed 1 |", side)), std::string::npos) << table;
  for (const char* side : {"colmap", "eto"}) {
    // | side | 1 | match s | mapper s | total s | registered | models | points | error |
    const size_t at = table.find(fmt::format("| {} | 1 |", side));
    ASSERT_NE(at, std::string::npos) << table;
    std::vector<std::string> cells;
    std::istringstream row(table.substr(at, table.find('\n', at) - at));
    for (std::string cell; std::getline(row, cell, '|');)
      if (cell.find_first_not_of(' ') != std::string::npos) cells.push_back(cell);
    ASSERT_EQ(cells.size(), 9u) << table;
    EXPECT_EQ(std::stoi(cells[5]), kViews) << side << ": registered\n" << table;
    EXPECT_GT(std::stoi(cells[7]), 100) << side << ": points\n" << table;
    EXPECT_LT(std::stod(cells[8]), 1.0) << side << ": reprojection error\n" << table;
  }
  EXPECT_NE(table.find("eto database: "), std::string::npos);
}

// scripts/track-filter.py counts the tracks of a database's verified matches and writes a copy
// that keeps the consistent tracks spanning at least 3 images (analysed again, the copy holds
// only such tracks, and all of their matches), or one with the inconsistent tracks split.
TEST_F(MatchPairsCli, TrackFilterKeepsTheLongConsistentTracks) {
  const std::string d = testing::ScratchDir();
  const auto r =
      RunEto(fmt::format("--threads 2 match-pairs --images {} --exhaustive --out {}/database.db "
                         "--inconsistent-tracks keep --max-pair-matches 0",
                         Images(), d));
  ASSERT_EQ(r.status, 0) << r.output;
  const std::string script = fmt::format("{}/scripts/track-filter.py", ETO_SOURCE_DIR);
  const auto all = RunShell(fmt::format("{} {}/database.db 2>&1", script, d));
  ASSERT_EQ(all.status, 0) << all.output;
  ASSERT_NE(all.output.find("inconsistent tracks hold"), std::string::npos) << all.output;
  const auto filtered = RunShell(fmt::format(
      "{0} {1}/database.db --out {1}/long.db --min-images 3 --drop-inconsistent 2>&1", script, d));
  ASSERT_EQ(filtered.status, 0) << filtered.output;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(filtered.output, m, std::regex(R"(kept (\d+) of (\d+) verified)")))
      << filtered.output;
  const long kept = std::stol(m[1]), total = std::stol(m[2]);
  EXPECT_GT(kept, 0);
  EXPECT_LT(kept, total);
  const auto again = RunShell(fmt::format("{} {}/long.db 2>&1", script, d));
  ASSERT_EQ(again.status, 0) << again.output;
  EXPECT_FALSE(std::regex_search(again.output, std::regex(R"(\n +2 +[1-9])"))) << again.output;
  EXPECT_NE(again.output.find("inconsistent tracks hold 0 of"), std::string::npos) << again.output;
  SQLite::Database sql(d + "/long.db");
  const long stored = sql.execAndGet("SELECT SUM(rows) FROM two_view_geometries").getInt64();
  EXPECT_EQ(stored, kept);
  // Splitting instead leaves every track consistent too; the two ways exclude each other.
  const auto split = RunShell(
      fmt::format("{0} {1}/database.db --out {1}/split.db --split-inconsistent 2>&1", script, d));
  ASSERT_EQ(split.status, 0) << split.output;
  const auto split_again = RunShell(fmt::format("{} {}/split.db 2>&1", script, d));
  EXPECT_NE(split_again.output.find("inconsistent tracks hold 0 of"), std::string::npos)
      << split_again.output;
  // eto's own tables split them by default: the script finds none there either, and (without
  // the per-pair budget) as many verified matches as its own split keeps.
  const auto merged =
      RunEto(fmt::format("merge --out {0}/default.db {0}/database.db --max-pair-matches 0", d));
  ASSERT_EQ(merged.status, 0) << merged.output;
  const auto default_again = RunShell(fmt::format("{} {}/default.db 2>&1", script, d));
  EXPECT_NE(default_again.output.find("inconsistent tracks hold 0 of"), std::string::npos)
      << default_again.output;
  ASSERT_TRUE(std::regex_search(split.output, m, std::regex(R"(kept (\d+) of)"))) << split.output;
  EXPECT_EQ(SQLite::Database(d + "/default.db")
                .execAndGet("SELECT SUM(rows) FROM two_view_geometries")
                .getInt64(),
            std::stol(m[1]));
  EXPECT_NE(RunShell(fmt::format("{0} {1}/database.db --out {1}/x.db --split-inconsistent "
                                 "--drop-inconsistent 2>&1",
                                 script, d))
                .status,
            0);
}

// Pairs of unrelated photos (opencv-doc's) enter two_view_geometries under COLMAP's own rule
// (15 inliers) with eto's matches, and not under the default rule; the related pairs verify
// under both, and SIFT's too.
TEST_F(MatchPairsCli, UnrelatedPhotosAreNotVerified) {
  const std::string data = ETO_OPENCV_DATA;
  if (!fs::exists(data + "/graf1.png")) GTEST_SKIP() << "opencv-doc is not installed";
  const std::string d = testing::ScratchDir();
  fs::create_directories(d + "/images");
  const std::vector<std::pair<std::string, std::string>> related = {
      {"graf1.png", "graf3.png"},
      {"aloeL.jpg", "aloeR.jpg"},
      {"leuvenA.jpg", "leuvenB.jpg"},
      {"Blender_Suzanne1.jpg", "Blender_Suzanne2.jpg"}};
  const std::vector<std::string> apart = {"graf1.png",        "aloeL.jpg",
                                          "leuvenA.jpg",      "Blender_Suzanne1.jpg",
                                          "box_in_scene.png", "home.jpg"};
  std::string list;
  for (const auto& [a, b] : related) {
    list += a + " " + b + "\n";
    for (const auto& name : {a, b}) fs::copy_file(data + "/" + name, d + "/images/" + name);
  }
  fs::copy_file(data + "/box_in_scene.png", d + "/images/box_in_scene.png");
  fs::copy_file(data + "/home.jpg", d + "/images/home.jpg");
  for (size_t i = 0; i < apart.size(); ++i)
    for (size_t j = i + 1; j < apart.size(); ++j) list += apart[i] + " " + apart[j] + "\n";
  WriteFileAtomic(d + "/pairs.txt", list);
  const auto verified = [&](const std::string& method, const std::string& flags) {
    const auto r = RunEto(fmt::format(
        "--threads 2 match-pairs --method {} --images {}/images --pairs {}/pairs.txt --out "
        "{}/{}.db --resize max:640 {}",
        method, d, d, d, method, flags));
    EXPECT_EQ(r.status, 0) << r.output;
    SQLite::Database sql(fmt::format("{}/{}.db", d, method));
    std::set<std::string> pairs;
    SQLite::Statement q(sql,
                        "SELECT a.name, b.name FROM two_view_geometries g JOIN images a ON "
                        "a.image_id = g.pair_id / 2147483647 JOIN images b ON b.image_id = "
                        "g.pair_id % 2147483647 WHERE g.rows > 0");
    while (q.executeStep())
      pairs.insert(q.getColumn(0).getString() + " " + q.getColumn(1).getString());
    return pairs;
  };
  std::set<std::string> truth;
  for (const auto& [a, b] : related) truth.insert(a < b ? a + " " + b : b + " " + a);
  // COLMAP's rule on eto's matches: chance geometry on unrelated pairs (the defect).
  EXPECT_GT(verified("eto", "--min-inliers 15 --min-inlier-ratio 0").size(), truth.size() + 5);
  EXPECT_EQ(verified("eto", ""), truth);  // the same stored matches, the default rule
  EXPECT_EQ(verified("sift", ""), truth);
}

}  // namespace
}  // namespace eto::batch
