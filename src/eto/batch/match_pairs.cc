#include "eto/batch/match_pairs.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <set>

#include "eto/io/image_io.h"
#include "eto/util/profile.h"
#include "eto/matching/factory.h"
#include "eto/model/weights_header.h"
#include "eto/io/visualize.h"
#include "eto/util/check.h"
#include "eto/util/progress.h"

namespace eto::batch {

std::shared_ptr<const ImageFeatures> FeatureCache::Find(const std::string& name) {
  const auto it = index_.find(name);
  if (it == index_.end()) {
    ++misses_;
    return nullptr;
  }
  ++hits_;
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

MatchPairsSummary MatchPairs(Matcher& matcher, const std::vector<ImagePair>& pairs,
                             MatchDatabase& db, const MatchPairsOptions& options) {
  CheckBatchOptions(matcher.options());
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
  FeatureCache cache(options.cache_bytes);
  std::set<std::string> recorded;
  for (const auto& im : db.Images()) recorded.insert(im.name);
  Profile profile;
  ProfileScope scope(profile);
  const auto features_of = [&](const std::string& name) {
    if (auto f = cache.Find(name)) return f;
    const std::string path = (std::filesystem::path(options.images_dir) / name).string();
    StageTimer decode("decode");
    const cv::Mat image = LoadImage(path);
    decode.Stop();
    auto f = matcher.Extract(image);
    if (!recorded.count(name)) {
      db.AddImage({name, image.cols, image.rows});
      recorded.insert(name);
    }
    cache.Insert(name, f);
    return f;
  };

  // The last pair that reads each image.
  std::unordered_map<std::string, size_t> last_use;
  for (size_t i = 0; i < todo.size(); ++i) last_use[todo[i].name0] = last_use[todo[i].name1] = i;

  std::unique_ptr<ProgressBar> bar;
  if (options.progress) bar = std::make_unique<ProgressBar>(todo.size(), "match-pairs");
  for (size_t i = 0; i < todo.size(); ++i) {
    const auto f0 = features_of(todo[i].name0);
    const auto f1 = features_of(todo[i].name1);
    for (const std::string* name : {&todo[i].name0, &todo[i].name1})
      if (last_use.at(*name) == i) cache.Release(*name);
    const Matches m = matcher.MatchFeatures(*f0, *f1);
    StageTimer write("database");
    db.AddPair(todo[i], m);
    write.Stop();
    if (!options.viz_dir.empty()) {
      StageTimer draw("pictures");
      DrawPair(options.viz_dir, todo[i], *f0, *f1, m);
    }
    ++summary.matched;
    summary.matches += m.size();
    if (bar) bar->Update(i + 1, fmt::format("{} matches", m.size()));
  }
  if (bar) bar->Finish();
  summary.cache_hits = cache.hits();
  summary.cache_misses = cache.misses();
  summary.cache_peak_images = cache.peak_size();
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  summary.stage_ms = profile.ms;
  return summary;
}

}  // namespace eto::batch
