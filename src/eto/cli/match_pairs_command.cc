// eto match-pairs --images DIR (--pairs FILE | --exhaustive | --sequential K) --out DB
//                 [--shard I/N] [--method NAME] ...
// eto merge --out DB SHARD_DB...
// eto export-matches DB --out FILE.jsonl
#include <SQLiteCpp/Exception.h>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <unistd.h>

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "eto/batch/colmap_export.h"
#include "eto/batch/match_database.h"
#include "eto/batch/match_pairs.h"
#include "eto/batch/pair_list.h"
#include "eto/cli/commands.h"
#include "eto/io/image_io.h"
#include "eto/io/matches_io.h"
#include "eto/matching/factory.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto::cli {

namespace {

using namespace eto::batch;

struct ColmapFlags {
  ColmapOptions options;
  std::string tracks = "merged";
  std::string inconsistent = ColmapOptions().split_inconsistent_tracks ? "split" : "keep";
  bool skip = false;
};

void AddColmapFlags(CLI::App* cmd, ColmapFlags& f) {
  cmd->add_option(
         "--tracks", f.tracks,
         "COLMAP keypoints: merged (an image's points within --merge-radius share one "
         "keypoint) or anchored (for one-pass eto matches: image 0's grid points are "
         "the keypoints tracks run through; a match joins one within --merge-radius, "
         "never another match; sharper models, but fewer images registered on a held-apart "
         "scene: see docs/MATCH_PAIRS.md)")
      ->check(CLI::IsMember({"merged", "anchored"}))
      ->capture_default_str();
  cmd->add_option("--merge-radius", f.options.merge_radius_px,
                  "COLMAP keypoints: see --tracks, in px (default: 2 merged, 1 anchored)");
  cmd->add_option("--max-keypoints", f.options.max_keypoints,
                  "COLMAP keypoints: at most this many per image, spread over it and ranked by "
                  "their matches' summed confidence; the others' matches are left out (default: "
                  "2000 for eto, all for keypoint methods; 0: all)");
  cmd->add_flag("--single-camera", f.options.single_camera,
                "COLMAP: one camera for all images (they must share one size)");
  cmd->add_option("--verify-px", f.options.ransac_px,
                  "COLMAP two_view_geometries: fundamental-matrix RANSAC threshold (px)")
      ->capture_default_str();
  cmd->add_option("--min-inliers", f.options.min_inliers,
                  "COLMAP two_view_geometries: inliers a verified pair needs (default: 64 for "
                  "eto, 15 for keypoint methods)");
  cmd->add_option("--min-inlier-ratio", f.options.min_inlier_ratio,
                  "COLMAP two_view_geometries: share of a pair's matches that must be inliers")
      ->capture_default_str();
  cmd->add_option("--inconsistent-tracks", f.inconsistent,
                  "COLMAP two_view_geometries: a track of verified matches that holds two "
                  "keypoints of one image is split (those keypoints' matches left out, the "
                  "rest of the track kept) or kept whole")
      ->check(CLI::IsMember({"split", "keep"}))
      ->capture_default_str();
  cmd->add_option("--max-pair-matches", f.options.max_pair_matches,
                  "COLMAP two_view_geometries: at most this many matches per pair, spread over "
                  "its first image and ranked by the length of their tracks (default: 128 for "
                  "eto, all for keypoint methods; 0: all)");
  cmd->add_flag("--no-colmap", f.skip, "do not (re)write the COLMAP tables");
}

void WriteColmap(MatchDatabase& db, const ColmapFlags& flags) {
  if (flags.skip) return;
  ColmapOptions options = flags.options;
  options.tracks = ParseTracks(flags.tracks);
  options.split_inconsistent_tracks = flags.inconsistent == "split";
  const ColmapSummary s = WriteColmapTables(db, options);
  fmt::print(
      "COLMAP tables: {} images, {} keypoints ({}; {} tracks, {:g} px), {} pairs, {} verified "
      "(>= {} inliers, >= {:g} % of the matches) with {} matches; {} tracks, {} inconsistent "
      "({}){}\n",
      s.images, s.keypoints,
      s.max_keypoints > 0 ? fmt::format("at most {} per image", s.max_keypoints) : "all",
      flags.tracks, options.MergeRadius(), s.pairs, s.verified_pairs, s.min_inliers,
      100 * s.min_inlier_ratio, s.verified_matches, s.tracks.tracks, s.tracks.inconsistent,
      options.split_inconsistent_tracks ? fmt::format("split: {} matches left out", s.split_matches)
                                        : std::string("kept whole"),
      s.max_pair_matches > 0 ? fmt::format("; at most {} matches per pair: {} left out",
                                           s.max_pair_matches, s.capped_matches)
                             : std::string());
}

// SQLite failures (disk full, locked file, ...) are the user's to fix, not internal errors.
template <typename F>
void WithDatabaseErrors(const std::string& path, F&& run) {
  try {
    run();
  } catch (const SQLite::Exception& e) {
    throw InvalidInput(fmt::format("database '{}': {}", path, e.what()));
  }
}

struct MatchPairsArgs {
  std::string images, pairs, out, shard = "1/1", viz;
  bool exhaustive = false, force = false;
  int sequential = 0;
  double cache_mb = 1024;
  int workers = MatchPairsOptions().workers;
  MatcherFlags matcher;
  ColmapFlags colmap;
};

void RunMatchPairs(const MatchPairsArgs& a) {
  const int sources = !a.pairs.empty() + a.exhaustive + (a.sequential > 0);
  ETO_REQUIRE(sources == 1, "give exactly one of --pairs FILE, --exhaustive, --sequential K");
  ETO_REQUIRE(a.cache_mb >= 0, "--cache-mb must be >= 0");
  ETO_REQUIRE(a.workers >= 1, "--workers must be >= 1, got {}", a.workers);
  // Everything is checked before the database is created: a refused run leaves nothing.
  const MatcherOptions options = MatcherFromFlags(a.matcher);
  CheckBatchOptions(options);
  a.colmap.options.Check();
  const Shard shard = Shard::Parse(a.shard);
  const auto names = ListImages(a.images);
  const auto all = !a.pairs.empty() ? ReadPairList(a.pairs, names)
                   : a.exhaustive   ? ExhaustivePairs(names)
                                    : SequentialPairs(names, a.sequential);
  const auto pairs = SelectShard(all, shard);
  auto matcher = CreateMatcher(options);
  const std::string signature = MatcherSignature(options);
  WithDatabaseErrors(a.out, [&] {
    MatchDatabase db(a.out, a.force);
    db.CheckMatcher(signature);
    MatchPairsOptions run;
    run.images_dir = a.images;
    run.cache_bytes = static_cast<size_t>(a.cache_mb * 1024 * 1024);
    run.viz_dir = a.viz;
    run.workers = a.workers;
    const MatchPairsSummary s = MatchPairs(*matcher, pairs, db, run);
    fmt::print(
        "{} pairs{} ({} images): {} matched now ({} matches, {:.1f} s, {:.1f} ms/pair), "
        "{} already stored; feature cache {} hits / {} misses, at most {} images held; database "
        "{}\n",
        s.requested, shard.IsWhole() ? "" : fmt::format(" in shard {}", a.shard), names.size(),
        s.matched, s.matches, s.seconds, s.matched ? 1000 * s.seconds / s.matched : 0.0, s.skipped,
        s.cache_hits, s.cache_misses, s.cache_peak_images, a.out);
    if (s.matched) {
      std::vector<std::string> stages;
      for (const auto& [stage, ms] : s.stage_ms)
        if (ms >= 0.05 * s.matched)
          stages.push_back(fmt::format("{} {:.1f}", stage, ms / s.matched));
      fmt::print("ms a pair by stage: {}\n",
                 stages.empty() ? "-" : fmt::format("{}", fmt::join(stages, ", ")));
    }
    // A shard holds part of the pairs: its COLMAP tables come from `eto merge`.
    if (shard.IsWhole()) WriteColmap(db, a.colmap);
  });
}

struct MergeArgs {
  std::string out;
  std::vector<std::string> inputs;
  ColmapFlags colmap;
  bool force = false;
};

// The database is built in a temporary file beside --out and renamed over it at the end: a
// refused or failed merge leaves --out as it was (or absent).
void RunMerge(const MergeArgs& a) {
  namespace fs = std::filesystem;
  a.colmap.options.Check();
  std::error_code ec;
  for (const auto& in : a.inputs) {
    ETO_REQUIRE(fs::weakly_canonical(in, ec) != fs::weakly_canonical(a.out, ec),
                "'{}' is both an input and the output", in);
    ETO_REQUIRE(fs::is_regular_file(in, ec), "database '{}' does not exist", in);
  }
  const fs::path out(a.out);
  const fs::path dir = out.has_parent_path() ? out.parent_path() : fs::path(".");
  ETO_REQUIRE(fs::is_directory(dir, ec), "cannot create database '{}': folder '{}' does not exist",
              a.out, dir.string());
  const std::string tmp =
      (dir / fmt::format(".{}.merge{}", out.filename().string(), ::getpid())).string();
  const auto remove_tmp = [&] {
    for (const char* suffix : {"", "-wal", "-shm", "-journal"}) fs::remove(tmp + suffix, ec);
  };
  remove_tmp();
  try {
    if (fs::exists(out, ec)) {
      // Merging into an existing database: check it (and lock it) as it is, then work on a copy.
      MatchDatabase check(a.out, a.force);
      check.sql().exec("PRAGMA wal_checkpoint(TRUNCATE)");
      fs::copy_file(out, tmp);
    }
    size_t pairs = 0;
    WithDatabaseErrors(a.out, [&] {
      MatchDatabase db(tmp, a.force);
      for (const auto& in : a.inputs) db.MergeFrom(in);
      pairs = db.PairCount();
      WriteColmap(db, a.colmap);
      db.sql().exec("PRAGMA wal_checkpoint(TRUNCATE)");
    });
    fs::rename(tmp, out);
    remove_tmp();
    fmt::print("{} pairs from {} databases in {}\n", pairs, a.inputs.size(), a.out);
  } catch (...) {
    remove_tmp();
    throw;
  }
}

struct ExportArgs {
  std::string db, out;
};

void RunExport(const ExportArgs& a) {
  std::error_code ec;
  ETO_REQUIRE(std::filesystem::is_regular_file(a.db, ec), "database '{}' does not exist", a.db);
  WithDatabaseErrors(a.db, [&] {
    MatchDatabase db(a.db);
    std::map<std::string, cv::Size> sizes;
    for (const auto& im : db.Images()) sizes[im.name] = {im.width, im.height};
    const std::string method = db.Matcher();
    std::string text;
    size_t n = 0;
    db.ForEachPair([&](const ImagePair& p, const Matches& m) {
      text += MatchesToJson(
          m, MatchInfo{p.name0, p.name1, method, sizes[p.name0], sizes[p.name1], 0.0});
      text += '\n';
      ++n;
    });
    WriteFileAtomic(a.out, text);
    fmt::print("{} pairs written to {}\n", n, a.out);
  });
}

}  // namespace

void AddMatchPairsCommand(CLI::App& app) {
  auto args = std::make_shared<MatchPairsArgs>();
  CLI::App* cmd = app.add_subcommand(
      "match-pairs",
      "Match many pairs of a folder of images into a database (COLMAP's format plus eto's "
      "raw matches); resumes where a killed run stopped");
  cmd->add_option("--images", args->images, "folder of images (searched recursively)")->required();
  cmd->add_option("--pairs", args->pairs,
                  "pair list: 'name0 name1' per line, names relative to --images");
  cmd->add_flag("--exhaustive", args->exhaustive, "every pair of images");
  cmd->add_option("--sequential", args->sequential,
                  "each image with the next K in name order (video)");
  cmd->add_flag("--force", args->force,
                "write into an existing database that eto did not make (e.g. COLMAP's own): its "
                "cameras, images, keypoints and matches are replaced");
  cmd->add_option("--out,-o", args->out, "database to create or resume (e.g. database.db)")
      ->required();
  cmd->add_option("--shard", args->shard,
                  "process shard I of N (deterministic 1/N of the pairs); merge shards with "
                  "`eto merge`")
      ->capture_default_str();
  cmd->add_option("--viz", args->viz, "write a picture of each pair's matches into this folder");
  cmd->add_option("--cache-mb", args->cache_mb, "memory for per-image features kept between pairs")
      ->capture_default_str();
  cmd->add_option("--workers", args->workers,
                  "pairs matched at once (at most --threads), each on an equal share of the "
                  "threads; the database is written in list order, the same whatever order the "
                  "pairs finish in")
      ->capture_default_str();
  args->matcher.resize = MatcherOptions{}.resize.ToString();
  // One pass a pair: for video and SfM the rewarp's second pass costs more time than the
  // mapper gains from it; and the batch settings on top (BatchSettings; docs/EXPERIMENTS.md).
  args->matcher.preset = "fast";
  args->matcher.command_sets = BatchSettings();
  AddMatcherFlags(cmd, args->matcher, "matching method");
  AddResizeFlag(cmd, args->matcher);
  AddColmapFlags(cmd, args->colmap);
  cmd->callback([args] { RunMatchPairs(*args); });

  auto merge = std::make_shared<MergeArgs>();
  CLI::App* mcmd = app.add_subcommand(
      "merge", "Combine match-pairs databases (e.g. shards) into one and write its COLMAP tables");
  mcmd->add_option("--out,-o", merge->out, "database to write (created if missing)")->required();
  mcmd->add_flag("--force", merge->force,
                 "write into an existing database that eto did not make (e.g. COLMAP's own)");
  mcmd->add_option("inputs", merge->inputs, "databases to merge")->required();
  AddColmapFlags(mcmd, merge->colmap);
  mcmd->callback([merge] { RunMerge(*merge); });

  auto exp = std::make_shared<ExportArgs>();
  CLI::App* ecmd = app.add_subcommand(
      "export-matches",
      "Write a database's matches as JSON lines: one object per pair, as `eto match --out "
      "x.json` writes (see docs/MATCH_PAIRS.md)");
  ecmd->add_option("database", exp->db, "database written by match-pairs or merge")->required();
  ecmd->add_option("--out,-o", exp->out, "output file (e.g. matches.jsonl)")->required();
  ecmd->callback([exp] { RunExport(*exp); });
}

}  // namespace eto::cli
