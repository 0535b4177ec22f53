// Batch matching: many pairs of a folder of images into a MatchDatabase, with per-image work
// cached, results written as it goes, resumable after a kill, and shardable.
#pragma once

#include <cstddef>
#include <list>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "eto/batch/match_database.h"
#include "eto/batch/pair_list.h"
#include "eto/matching/matcher.h"
#include "eto/util/profile.h"

namespace eto::batch {

// A least-recently-used cache of per-image features, bounded in bytes (an entry larger than
// the whole budget is still kept alone, so a pair can always be matched).
class FeatureCache {
 public:
  explicit FeatureCache(size_t max_bytes) : max_bytes_(max_bytes) {}
  std::shared_ptr<const ImageFeatures> Find(const std::string& name);
  void Insert(const std::string& name, std::shared_ptr<const ImageFeatures> features);
  // Drops an image no pair needs any more (nothing when it is not held).
  void Release(const std::string& name);
  size_t bytes() const { return bytes_; }
  size_t size() const { return entries_.size(); }
  size_t peak_size() const { return peak_size_; }  // the most images held at once

 private:
  using Entry = std::pair<std::string, std::shared_ptr<const ImageFeatures>>;
  size_t max_bytes_, bytes_ = 0, peak_size_ = 0;
  std::list<Entry> entries_;  // most recent first
  std::unordered_map<std::string, std::list<Entry>::iterator> index_;
};

struct MatchPairsOptions {
  std::string images_dir;
  // Bytes of per-image features kept between pairs.
  size_t cache_bytes = size_t{1} << 30;
  // Pairs matched at once (at most one a thread), each worker on an equal share of the
  // calling thread's threads, so that small pairs' serial parts and their parallel regions'
  // waits overlap. A worker past the first waits while other processes keep its cores busy.
  // The database is written in list order, so it does not depend on the order pairs finish
  // in; at one thread a worker it equals a one-thread run's, byte for byte.
  int workers = 1;
  bool progress = true;
  // When set, a picture of each pair's matches (on the images as the matcher saw them) is
  // written there as NAME0__NAME1.png ('/' in names becomes '_'), e.g. a.jpg__b.jpg.png.
  std::string viz_dir;
};

struct MatchPairsSummary {
  size_t requested = 0;  // pairs asked for (after sharding)
  size_t skipped = 0;    // already in the database
  size_t matched = 0;    // matched by this run
  size_t matches = 0;    // correspondences written by this run
  double seconds = 0;
  // Each image's features are dropped after the last pair that reads them, so the cache holds
  // what the pairs still to come need: for sequential pairs, the overlap's images. Memory
  // freed that way is reused by the next image's features instead of new pages (beer_can's
  // 71 frames, --sequential 5: 42 -> 37 ms a pair, 1.4 GB -> 0.5 GB).
  size_t cache_hits = 0, cache_misses = 0, cache_peak_images = 0;
  // Where the time went (eto/util/profile.h): decode, the matcher's stages (the backbone once
  // per image the cache misses), database (writing each pair), pictures (--viz); ms summed
  // over the run.
  StageTimes stage_ms;
};

// Settings (`KEY=VALUE`, as `--set`) that batch matching applies on top of its preset and
// before the user's own: eto's patch alignment drops matches whose patches correlate under
// 0.6 after alignment (fast's 0.3), and the matches it could not align, which keep the
// network's target, whatever the preset (fast drops them too). Each chosen on training
// scenes' video frames and confirmed on a held-apart one (docs/EXPERIMENTS.md): the mapper's
// time and error fall with the imprecise matches.
const std::vector<std::string>& BatchSettings();

// A text that identifies how `options` make matches: the method, the resize, for eto the
// model by the checksum of its tensors (the shipped one when no path is given) and every
// inference setting in effect (the options' or the file's own), the stages' settings; a
// database keeps one so that a resumed run cannot mix two matchers or two settings of one.
std::string MatcherSignature(const MatcherOptions& options);

// Matches every pair of `pairs` not yet in `db`, committing each pair as it finishes.
// Image names are relative to options.images_dir. Throws InvalidInput naming the image when
// one cannot be read (pairs finished before stay stored; a rerun resumes).
// Throws InvalidInput for options batch matching cannot honour (the view search): call it
// before creating anything.
void CheckBatchOptions(const MatcherOptions& options);

MatchPairsSummary MatchPairs(Matcher& matcher, const std::vector<ImagePair>& pairs,
                             MatchDatabase& db, const MatchPairsOptions& options);

}  // namespace eto::batch
