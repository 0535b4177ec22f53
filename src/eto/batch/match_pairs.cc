#include "eto/batch/match_pairs.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <exception>
#include <filesystem>
#include <future>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

#include "eto/io/image_io.h"
#include "eto/util/profile.h"
#include "eto/matching/factory.h"
#include "eto/model/weights_header.h"
#include "eto/io/visualize.h"
#include "eto/util/check.h"
#include "eto/util/progress.h"
#include "eto/util/runtime.h"

namespace eto::batch {

std::shared_ptr<const ImageFeatures> FeatureCache::Find(const std::string& name) {
  const auto it = index_.find(name);
  if (it == index_.end()) return nullptr;
  entries_.splice(entries_.begin(), entries_, it->second);
  return it->second->second;
}

void FeatureCache::Insert(const std::string& name, std::shared_ptr<const ImageFeatures> f) {
  if (const auto it = index_.find(name); it != index_.end()) {
    bytes_ -= it->second->second->Bytes();
    entries_.erase(it->second);
    index_.erase(it);
  }
  bytes_ += f->Bytes();
  entries_.emplace_front(name, std::move(f));
  index_[name] = entries_.begin();
  while (entries_.size() > 1 && bytes_ > max_bytes_) {
    bytes_ -= entries_.back().second->Bytes();
    index_.erase(entries_.back().first);
    entries_.pop_back();
  }
  peak_size_ = std::max(peak_size_, entries_.size());
}

void FeatureCache::Release(const std::string& name) {
  const auto it = index_.find(name);
  if (it == index_.end()) return;
  bytes_ -= it->second->second->Bytes();
  entries_.erase(it->second);
  index_.erase(it);
}

namespace {

// A picture of `m` (original pixels) drawn on the two images as the matcher saw them.
void DrawPair(const std::string& dir, const ImagePair& pair, const ImageFeatures& f0,
              const ImageFeatures& f1, const Matches& m) {
  Matches seen;
  seen.Reserve(m.size());
  for (size_t i = 0; i < m.size(); ++i) {
    const cv::Point2d p = f0.resized.transform.ToResized(m.keypoints0[i]);
    const cv::Point2d q = f1.resized.transform.ToResized(m.keypoints1[i]);
    seen.Add(cv::Point2f(p), cv::Point2f(q), m.confidence[i]);
  }
  std::string name = pair.name0 + "__" + pair.name1;
  std::replace(name.begin(), name.end(), '/', '_');
  SaveImage(dir + "/" + name + ".png", DrawMatches(f0.resized.Valid(), f1.resized.Valid(), seen));
}

// The rewarp's settings, for a method that runs it (eto under auto, any method under on).
std::string RewarpSignature(const RewarpOptions& r) {
  std::string s = fmt::format(" rewarp=ransac:{},inliers:{},distortion:{}", r.ransac_px,
                              r.min_inliers, r.min_distortion);
  // Named only when the passes are compared at another threshold than the homography's (as
  // before these options), so that older databases resume.
  if (r.compare_px != r.ransac_px)
    s += fmt::format(",compare:{},planar:{}", r.compare_px, r.planar_share);
  return s;
}

}  // namespace

std::string MatcherSignature(const MatcherOptions& o) {
  std::string s = fmt::format("method={} resize={}", o.method, o.resize.ToString());
  if (o.method == "eto") {
    // The model by its content (the checksum of its tensors, whatever its file is called) and
    // the settings in effect: the options' where given, else the file's own.
    const std::string path = o.model_path.empty() ? DefaultModelPath() : o.model_path;
    const model::WeightsHeader header = model::ReadWeightsHeader(path);
    const model::InferenceSettings own = header.Settings();
    const model::InferenceSettings& set = o.inference;
    s += fmt::format(
        " model_tensors_fnv1a={} dtype={} coarse_threshold={} fine_threshold={} "
        "peak_radius={} seg_verify={}",
        header.checksum.empty() ? "none" : header.checksum, o.dtype,
        set.coarse_threshold.value_or(*own.coarse_threshold),
        set.fine_threshold.value_or(*own.fine_threshold),
        set.peak_radius.value_or(*own.peak_radius), set.seg_verify.value_or(*own.seg_verify));
    if (o.rewarp.use != StageUse::kOff) s += RewarpSignature(o.rewarp);
    if (o.align_patches) {
      const PatchAlignmentOptions& a = o.alignment;
      s += fmt::format(
          " align=radius:{},iterations:{},max_shift:{},blur:{},texture:{},contrast:{},"
          "affine:{},zncc:{}",
          a.radius, a.iterations, a.max_shift_px, a.blur_sigma, a.min_texture, a.min_contrast,
          a.affine, a.min_zncc);
      // The 6-parameter fit's settings (sampling step, damping, stopping rules).
      s += fmt::format(",step:{},fit_map:{},damping:{},max_map_change:{},converged:{}",
                       a.sample_step, a.estimate_affine, a.affine_damping, a.max_affine_change,
                       a.converged_px);
      // Recorded only when off, so that databases made before the setting existed resume.
      if (!a.keep_unaligned) s += ",drop_unaligned";
    }
  } else {
    s += fmt::format(" max_features={} ratio={} orb_ratio={} cross_check={}", o.max_features,
                     o.ratio, o.orb_ratio, o.cross_check);
    if (o.rewarp.use == StageUse::kOn) s += RewarpSignature(o.rewarp);
  }
  return s;
}

const std::vector<std::string>& BatchSettings() {
  static const std::vector<std::string> settings = {"align.min_zncc=0.6",
                                                    "align.keep_unaligned=false"};
  return settings;
}

void CheckBatchOptions(const MatcherOptions& options) {
  const ViewSearchOptions& views = options.view_search;
  ETO_REQUIRE(views.use != StageUse::kOn || !views.HasViews(),
              "match-pairs reuses each image's features across its pairs, which the view search "
              "cannot (it matches new views of image 0): drop --set view_search=on (the pairs "
              "then match in one view), or match the hard pairs one by one with "
              "`eto match`");
}

namespace {

// The shared state of one MatchPairs run: the features of the images in use (each extracted
// once however many workers ask for it at once), the pairs' results, written to the database
// in list order whatever order they finish in, and the first error.
class BatchRun {
 public:
  BatchRun(Matcher& matcher, const std::vector<ImagePair>& todo, MatchDatabase& db,
           const MatchPairsOptions& options)
      : matcher_(matcher),
        todo_(todo),
        db_(db),
        options_(options),
        cache_(options.cache_bytes),
        results_(todo.size()) {
    for (const auto& im : db.Images()) recorded_.insert(im.name);
    for (const auto& p : todo) ++uses_[p.name0], ++uses_[p.name1];
    if (options.progress) bar_ = std::make_unique<ProgressBar>(todo.size(), "match-pairs");
  }

  // Matches pairs until none is left or a worker has failed. worker: 0, 1, ...; a worker
  // other than the first waits while the cores other processes leave cannot hold it.
  void Work(int worker, int threads_per_worker) {
    while (!failed_) {
      if (worker > 0 && (worker + 1) * threads_per_worker > CoresBesideLoad()) {
        if (next_ >= todo_.size()) return;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        continue;
      }
      const size_t i = next_.fetch_add(1);
      if (i >= todo_.size()) return;
      try {
        MatchOne(i);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(mutex_);
        if (!error_) error_ = std::current_exception();
        failed_ = true;
      }
    }
  }

  void Finish(MatchPairsSummary& summary) {
    if (error_) std::rethrow_exception(error_);
    if (bar_) bar_->Finish();
    summary.cache_hits = lookups_ - extracted_;  // from the cache or another worker
    summary.cache_misses = extracted_;
    summary.cache_peak_images = cache_.peak_size();
    summary.matched = written_;
    summary.matches = matches_;
  }

 private:
  using Features = std::shared_ptr<const ImageFeatures>;

  void MatchOne(size_t i) {
    const ImagePair& pair = todo_[i];
    const Features f0 = FeaturesOf(pair.name0), f1 = FeaturesOf(pair.name1);
    Matches m = matcher_.MatchFeatures(*f0, *f1);
    if (!options_.viz_dir.empty()) {
      StageTimer draw("pictures");
      DrawPair(options_.viz_dir, pair, *f0, *f1, m);
    }
    const std::lock_guard<std::mutex> lock(mutex_);
    for (const std::string* name : {&pair.name0, &pair.name1})
      if (--uses_.at(*name) == 0) cache_.Release(*name);  // no pair to come reads it
    results_[i] = std::move(m);
    // The finished pairs at the front of the list go to the database in order, so that a
    // run's database is the same whatever order its pairs finish in.
    for (; written_ < todo_.size() && results_[written_]; ++written_) {
      StageTimer write("database");
      for (const std::string* name : {&todo_[written_].name0, &todo_[written_].name1})
        if (recorded_.insert(*name).second) {
          const auto [width, height] = sizes_.at(*name);
          db_.AddImage({*name, width, height});
        }
      db_.AddPair(todo_[written_], *results_[written_]);
      write.Stop();
      matches_ += results_[written_]->size();
      if (bar_) bar_->Update(written_ + 1, fmt::format("{} matches", results_[written_]->size()));
      results_[written_].reset();
    }
  }

  // The image's features: from the cache, from the worker already extracting them, or
  // extracted here.
  Features FeaturesOf(const std::string& name) {
    std::promise<Features> promise;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      ++lookups_;
      if (Features f = cache_.Find(name)) return f;
      if (const auto it = pending_.find(name); it != pending_.end()) {
        const std::shared_future<Features> other = it->second;
        lock.unlock();
        return other.get();
      }
      pending_.emplace(name, promise.get_future().share());
    }
    try {
      const std::string path = (std::filesystem::path(options_.images_dir) / name).string();
      StageTimer decode("decode");
      const cv::Mat image = LoadImage(path);
      decode.Stop();
      Features f = matcher_.Extract(image);
      const std::lock_guard<std::mutex> lock(mutex_);
      ++extracted_;
      sizes_[name] = {image.cols, image.rows};
      cache_.Insert(name, f);
      pending_.erase(name);
      promise.set_value(f);
      return f;
    } catch (...) {
      const std::lock_guard<std::mutex> lock(mutex_);
      pending_.erase(name);
      promise.set_exception(std::current_exception());
      throw;
    }
  }

  Matcher& matcher_;
  const std::vector<ImagePair>& todo_;
  MatchDatabase& db_;
  const MatchPairsOptions& options_;
  std::mutex mutex_;  // guards everything below, and the database
  FeatureCache cache_;
  std::unordered_map<std::string, std::shared_future<Features>> pending_;
  std::unordered_map<std::string, size_t> uses_;                // pairs still to finish, per image
  std::set<std::string> recorded_;                              // in the database
  std::unordered_map<std::string, std::pair<int, int>> sizes_;  // width, height
  size_t lookups_ = 0, extracted_ = 0;
  std::vector<std::optional<Matches>> results_;
  size_t written_ = 0, matches_ = 0;
  std::unique_ptr<ProgressBar> bar_;
  std::atomic<size_t> next_{0};
  std::atomic<bool> failed_{false};
  std::exception_ptr error_;
};

}  // namespace

MatchPairsSummary MatchPairs(Matcher& matcher, const std::vector<ImagePair>& pairs,
                             MatchDatabase& db, const MatchPairsOptions& options) {
  CheckBatchOptions(matcher.options());
  ETO_REQUIRE(options.workers >= 1, "match-pairs needs at least one worker, got {}",
              options.workers);
  const auto start = std::chrono::steady_clock::now();
  MatchPairsSummary summary;
  summary.requested = pairs.size();
  const auto stored = db.StoredPairs();
  std::vector<ImagePair> todo;
  for (const auto& p : pairs) {
    if (stored.count({p.name0, p.name1}))
      ++summary.skipped;
    else
      todo.push_back(p);
  }

  if (!options.viz_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(options.viz_dir, ec);
    ETO_REQUIRE(std::filesystem::is_directory(options.viz_dir),
                "cannot create the picture folder '{}'", options.viz_dir);
  }
  BatchRun run(matcher, todo, db, options);
  // At most one worker a thread, and a pair each.
  const int workers = static_cast<int>(std::min<size_t>(
      {static_cast<size_t>(options.workers), static_cast<size_t>(std::max(1, NumThreads())),
       std::max<size_t>(todo.size(), 1)}));
  std::vector<Profile> profiles(workers);
  if (workers == 1) {
    // On the calling thread, at its thread count (adapted to the load pair by pair).
    ProfileScope scope(profiles[0]);
    run.Work(0, NumThreads());
  } else {
    // Each worker a share of the threads, pinned for the run.
    const int threads = std::max(1, NumThreads() / workers);
    std::vector<std::thread> threads_of_workers;
    for (int w = 0; w < workers; ++w)
      threads_of_workers.emplace_back([&, w] {
        PinThreadsOfThisThread(threads);
        ProfileScope scope(profiles[w]);
        run.Work(w, threads);
      });
    for (auto& t : threads_of_workers) t.join();
  }
  run.Finish(summary);
  Profile all;
  for (const Profile& p : profiles) all.Add(p);
  summary.stage_ms = all.ms;
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace eto::batch
