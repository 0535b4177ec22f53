#include "eto/batch/colmap_export.h"

#include <SQLiteCpp/Statement.h>
#include <SQLiteCpp/Transaction.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <optional>
#include <unordered_set>
#include <numeric>
#include <opencv2/calib3d.hpp>

#include "eto/batch/colmap_schema.h"
#include "eto/batch/track_graph.h"
#include "eto/util/check.h"
#include "eto/util/runtime.h"

namespace eto::batch {

namespace {

template <typename T>
void BindVector(SQLite::Statement& q, int index, const std::vector<T>& v) {
  q.bind(index, v.data(), static_cast<int>(v.size() * sizeof(T)));
}

std::vector<uint32_t> ReadIds(const SQLite::Column& c) {
  std::vector<uint32_t> ids(static_cast<size_t>(c.getBytes()) / sizeof(uint32_t));
  if (!ids.empty()) std::memcpy(ids.data(), c.getBlob(), ids.size() * sizeof(uint32_t));
  return ids;
}

}  // namespace

void ColmapOptions::Check() const {
  ETO_REQUIRE(merge_radius_px == -1 || (merge_radius_px >= 0 && merge_radius_px <= 50),
              "merge radius must be -1 (the tracks' own) or in [0, 50] px, got {}",
              merge_radius_px);
  ETO_REQUIRE(max_keypoints == -1 || max_keypoints == 0 ||
                  (max_keypoints >= 64 && max_keypoints <= 10000000),
              "max keypoints must be -1 (the method's own), 0 (all) or in [64, 10000000], got {}",
              max_keypoints);
  ETO_REQUIRE(max_pair_matches == -1 || max_pair_matches == 0 ||
                  (max_pair_matches >= 16 && max_pair_matches <= 10000000),
              "max pair matches must be -1 (the method's own), 0 (all) or in [16, 10000000], got "
              "{}",
              max_pair_matches);
  ETO_REQUIRE(ransac_px > 0, "verification threshold must be > 0 px, got {}", ransac_px);
  ETO_REQUIRE(ransac_confidence > 0 && ransac_confidence < 1,
              "verification confidence must be in (0, 1), got {}", ransac_confidence);
  ETO_REQUIRE(min_inliers == 0 || min_inliers >= 8, "min inliers must be >= 8, got {}",
              min_inliers);
  ETO_REQUIRE(min_inlier_ratio >= 0 && min_inlier_ratio <= 1,
              "min inlier ratio must be in [0, 1], got {}", min_inlier_ratio);
}

Tracks ParseTracks(const std::string& name) {
  if (name == "merged") return Tracks::kMerged;
  if (name == "anchored") return Tracks::kAnchored;
  throw InvalidInput(fmt::format("tracks must be merged or anchored, got '{}'", name));
}

double ColmapOptions::MergeRadius() const {
  if (merge_radius_px >= 0) return merge_radius_px;
  return tracks == Tracks::kAnchored ? 1.0 : 2.0;
}

namespace {

bool IsEto(const std::string& matcher_signature) {
  return matcher_signature.rfind("method=eto ", 0) == 0 || matcher_signature == "method=eto";
}

}  // namespace

int MinInliers(const std::string& matcher_signature) { return IsEto(matcher_signature) ? 64 : 15; }

int MaxKeypoints(const std::string& matcher_signature) {
  return IsEto(matcher_signature) ? 2000 : 0;
}

int MaxPairMatches(const std::string& matcher_signature) {
  return IsEto(matcher_signature) ? 128 : 0;
}

KeypointMerger::KeypointMerger(double radius) : radius_(radius) {}

int64_t KeypointMerger::Cell(float v) const {
  return static_cast<int64_t>(std::floor(v / std::max(radius_, 1e-3)));
}

int64_t KeypointMerger::Nearest(const cv::Point2f& p, uint32_t among) const {
  if (radius_ <= 0) return -1;
  const int64_t cx = Cell(p.x), cy = Cell(p.y);
  double best = radius_ * radius_;
  int64_t found = -1;
  for (int64_t dx = -1; dx <= 1; ++dx) {
    for (int64_t dy = -1; dy <= 1; ++dy) {
      const auto it = grid_.find(CellKey(cx + dx, cy + dy));
      if (it == grid_.end()) continue;
      for (uint32_t k : it->second) {
        if (k >= among) continue;
        const double ex = keypoints_[k].x - p.x, ey = keypoints_[k].y - p.y;
        const double d = ex * ex + ey * ey;
        if (d <= best && (found < 0 || d < best || k < found)) {
          best = d;
          found = k;
        }
      }
    }
  }
  return found;
}

uint32_t KeypointMerger::AddExact(const cv::Point2f& p) {
  const auto it = grid_.find(CellKey(Cell(p.x), Cell(p.y)));
  if (it != grid_.end())
    for (uint32_t k : it->second)
      if (keypoints_[k] == p) return k;
  return Insert(p);
}

uint32_t KeypointMerger::Add(const cv::Point2f& p) {
  if (radius_ <= 0) return AddExact(p);  // only identical positions merge
  const int64_t found = Nearest(p);
  return found >= 0 ? static_cast<uint32_t>(found) : Insert(p);
}

uint32_t KeypointMerger::Insert(const cv::Point2f& p) {
  const auto id = static_cast<uint32_t>(keypoints_.size());
  keypoints_.push_back(p);
  grid_[CellKey(Cell(p.x), Cell(p.y))].push_back(id);
  return id;
}

std::vector<uint32_t> SelectKeypoints(const std::vector<cv::Point2f>& keypoints,
                                      const std::vector<double>& score, cv::Size image_size,
                                      int max_keypoints) {
  ETO_REQUIRE(score.size() == keypoints.size(), "select keypoints: {} scores for {} keypoints",
              score.size(), keypoints.size());
  const size_t n = keypoints.size();
  std::vector<uint32_t> ids(n);
  if (max_keypoints <= 0 || n <= static_cast<size_t>(max_keypoints)) {
    std::iota(ids.begin(), ids.end(), uint32_t{0});
    return ids;
  }
  const double w = std::max(1, image_size.width), h = std::max(1, image_size.height);
  const double side = std::sqrt(w * h / max_keypoints);
  const int cols = std::max(1, static_cast<int>(std::ceil(w / side)));
  const int rows = std::max(1, static_cast<int>(std::ceil(h / side)));
  const auto better = [&](uint32_t a, uint32_t b) {
    return score[a] > score[b] || (score[a] == score[b] && a < b);
  };
  std::vector<std::vector<uint32_t>> cells(static_cast<size_t>(cols) * rows);
  for (uint32_t k = 0; k < n; ++k) {
    const int cx = std::clamp(static_cast<int>(std::floor(keypoints[k].x / side)), 0, cols - 1);
    const int cy = std::clamp(static_cast<int>(std::floor(keypoints[k].y / side)), 0, rows - 1);
    cells[static_cast<size_t>(cy) * cols + cx].push_back(k);
  }
  for (auto& c : cells) std::sort(c.begin(), c.end(), better);
  std::vector<bool> kept(n, false);
  size_t taken = 0;
  std::vector<uint32_t> round;
  for (size_t r = 0; taken < static_cast<size_t>(max_keypoints); ++r) {
    round.clear();
    for (const auto& c : cells)
      if (r < c.size()) round.push_back(c[r]);
    if (round.empty()) break;
    std::sort(round.begin(), round.end(), better);
    for (uint32_t k : round) {
      if (taken == static_cast<size_t>(max_keypoints)) break;
      kept[k] = true;
      ++taken;
    }
  }
  uint32_t next = 0;
  for (size_t k = 0; k < n; ++k) ids[k] = kept[k] ? next++ : kDroppedKeypoint;
  return ids;
}

std::vector<size_t> OneToOneIndices(const std::vector<float>& confidence,
                                    const std::vector<uint32_t>& ids0,
                                    const std::vector<uint32_t>& ids1) {
  ETO_REQUIRE(ids0.size() == confidence.size() && ids1.size() == confidence.size(),
              "one-to-one: {} confidences for {} and {} keypoint ids", confidence.size(),
              ids0.size(), ids1.size());
  std::vector<size_t> order;
  order.reserve(confidence.size());
  for (size_t i = 0; i < confidence.size(); ++i)
    if (ids0[i] != kDroppedKeypoint && ids1[i] != kDroppedKeypoint) order.push_back(i);
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return confidence[a] > confidence[b]; });
  uint32_t n0 = 0, n1 = 0;
  for (size_t i : order) {
    n0 = std::max(n0, ids0[i] + 1);
    n1 = std::max(n1, ids1[i] + 1);
  }
  std::vector<bool> used0(n0), used1(n1);
  std::vector<size_t> kept;
  for (size_t i : order) {
    if (used0[ids0[i]] || used1[ids1[i]]) continue;
    used0[ids0[i]] = used1[ids1[i]] = true;
    kept.push_back(i);
  }
  return kept;
}

namespace {

using ImageIds = std::map<std::string, int64_t>;

// COLMAP's cameras and images tables: one SIMPLE_RADIAL camera per image (or one for all).
void WriteCamerasAndImages(SQLite::Database& sql, const std::vector<StoredImage>& images,
                           const ColmapOptions& o) {
  SQLite::Statement camera(sql,
                           "INSERT INTO cameras (camera_id, model, width, height, params, "
                           "prior_focal_length) VALUES (?, ?, ?, ?, ?, 0)");
  SQLite::Statement image(sql, "INSERT INTO images (image_id, name, camera_id) VALUES (?, ?, ?)");
  for (size_t i = 0; i < images.size(); ++i) {
    const auto& im = images[i];
    const int64_t id = static_cast<int64_t>(i + 1);
    const int64_t camera_id = o.single_camera ? 1 : id;
    if (!o.single_camera || i == 0) {
      // SIMPLE_RADIAL: f, cx, cy, k; COLMAP's principal point of a w x h image is (w/2, h/2).
      const std::vector<double> params = {1.2 * std::max(im.width, im.height), im.width / 2.0,
                                          im.height / 2.0, 0.0};
      camera.bind(1, camera_id);
      camera.bind(2, kColmapSimpleRadial);
      camera.bind(3, im.width);
      camera.bind(4, im.height);
      BindVector(camera, 5, params);
      camera.exec();
      camera.reset();
    }
    image.bind(1, id);
    image.bind(2, im.name);
    image.bind(3, camera_id);
    image.exec();
    image.reset();
  }
}

// A point's exact position as one key (anchors are the same floats in every pair).
uint64_t PositionKey(const cv::Point2f& p) {
  uint32_t x, y;
  std::memcpy(&x, &p.x, sizeof x);
  std::memcpy(&y, &p.y, sizeof y);
  return (static_cast<uint64_t>(x) << 32) | y;
}

using KeptAnchors = std::map<std::string, std::unordered_set<uint64_t>>;

// Tracks::kAnchored, first pass: per image, the anchors (its points as image 0) the budget
// keeps. An image whose anchors are matched in m pairs on average gets max_keypoints / (1 + m)
// of them, so that its anchors and the matches other images' anchors bring it come to about
// max_keypoints.
KeptAnchors SelectAnchors(MatchDatabase& db, const std::vector<StoredImage>& images,
                          int max_keypoints) {
  KeptAnchors kept;
  for (const auto& im : images) {
    KeypointMerger anchors(0.0);
    std::vector<double> score;
    size_t points = 0;
    db.ForEachPairOf(im.name, [&](const ImagePair& pair, const Matches& m) {
      if (pair.name0 != im.name) return;
      for (size_t i = 0; i < m.size(); ++i) {
        const uint32_t id = anchors.Add(m.keypoints0[i]);
        if (id >= score.size()) score.resize(id + 1, 0.0);
        score[id] += m.confidence[i];
      }
      points += m.size();
    });
    const size_t n = anchors.keypoints().size();
    int budget = 0;  // all
    if (max_keypoints > 0 && n > 0) {
      const double mean_matches = static_cast<double>(points) / static_cast<double>(n);
      budget = std::max(1, static_cast<int>(max_keypoints / (1.0 + mean_matches)));
    }
    const std::vector<uint32_t> ids =
        SelectKeypoints(anchors.keypoints(), score, cv::Size(im.width, im.height), budget);
    auto& set = kept[im.name];
    for (size_t k = 0; k < n; ++k)
      if (ids[k] != kDroppedKeypoint) set.insert(PositionKey(anchors.keypoints()[k]));
  }
  return kept;
}

// One image's points over its pairs as keypoints: each pair side's keypoint ids, and per
// keypoint its summed match confidence and, for anchored tracks, whether it is a kept anchor
// of this image or the match of a kept anchor of another.
struct ImageKeypoints {
  struct Side {
    ImagePair pair;
    int side;
    std::vector<uint32_t> ids;
  };
  std::vector<Side> sides;
  std::vector<cv::Point2f> points;
  std::vector<double> score;
  std::vector<char> kept_anchor, kept_match;
};

// Tracks::kMerged: every point joins the nearest keypoint within the merge radius.
ImageKeypoints MergedKeypoints(MatchDatabase& db, const std::string& name, double radius) {
  ImageKeypoints k;
  KeypointMerger merger(radius);
  db.ForEachPairOf(name, [&](const ImagePair& pair, const Matches& m) {
    for (int side = 0; side < 2; ++side) {
      if ((side == 0 ? pair.name0 : pair.name1) != name) continue;
      const auto& points = side == 0 ? m.keypoints0 : m.keypoints1;
      ImageKeypoints::Side s{pair, side, {}};
      s.ids.reserve(points.size());
      for (size_t i = 0; i < points.size(); ++i) {
        const uint32_t id = merger.Add(points[i]);
        if (id >= k.score.size()) k.score.resize(id + 1, 0.0);
        k.score[id] += m.confidence[i];
        s.ids.push_back(id);
      }
      k.sides.push_back(std::move(s));
    }
  });
  k.points = merger.keypoints();
  return k;
}

// Tracks::kAnchored: the image's anchors (its points as image 0) first, one keypoint per
// position; then each of its points as image 1 joins the nearest anchor within `link_radius`
// (joining two anchors' tracks) or stays a keypoint of its own.
ImageKeypoints AnchoredKeypoints(MatchDatabase& db, const std::string& name, double link_radius,
                                 const KeptAnchors& kept_anchors) {
  ImageKeypoints k;
  KeypointMerger merger(link_radius);
  const auto grow = [&k](uint32_t id) {
    if (id < k.score.size()) return;
    k.score.resize(id + 1, 0.0);
    k.kept_anchor.resize(id + 1, 0);
    k.kept_match.resize(id + 1, 0);
  };
  struct Pending {  // a point as image 1, placed once every anchor is known
    size_t side, index;
    cv::Point2f point;
    float confidence;
    bool source_kept;
  };
  std::vector<Pending> pending;
  const auto& own = kept_anchors.at(name);
  db.ForEachPairOf(name, [&](const ImagePair& pair, const Matches& m) {
    const auto& source = kept_anchors.at(pair.name0);
    for (int side = 0; side < 2; ++side) {
      if ((side == 0 ? pair.name0 : pair.name1) != name) continue;
      ImageKeypoints::Side s{pair, side, std::vector<uint32_t>(m.size(), kDroppedKeypoint)};
      for (size_t i = 0; i < m.size(); ++i) {
        if (side == 1) {
          pending.push_back({k.sides.size(), i, m.keypoints1[i], m.confidence[i],
                             source.count(PositionKey(m.keypoints0[i])) > 0});
          continue;
        }
        const uint32_t id = merger.AddExact(m.keypoints0[i]);
        grow(id);
        k.score[id] += m.confidence[i];
        if (own.count(PositionKey(m.keypoints0[i]))) k.kept_anchor[id] = 1;
        s.ids[i] = id;
      }
      k.sides.push_back(std::move(s));
    }
  });
  // Keypoints 0 .. anchors - 1 are the anchors: a point as image 1 links to the nearest.
  const auto anchors = static_cast<uint32_t>(merger.keypoints().size());
  for (const Pending& p : pending) {
    const int64_t nearest = merger.Nearest(p.point, anchors);
    const uint32_t id = nearest >= 0 ? static_cast<uint32_t>(nearest) : merger.AddExact(p.point);
    grow(id);
    k.score[id] += p.confidence;
    if (id >= anchors && p.source_kept) k.kept_match[id] = 1;
    k.sides[p.side].ids[p.index] = id;
  }
  k.points = merger.keypoints();
  return k;
}

// Anchored tracks' budget on one image: every kept anchor, then the kept anchors' matches
// within what the budget leaves, spread over the image (SelectKeypoints).
std::vector<uint32_t> SelectAnchored(const ImageKeypoints& k, cv::Size size, int max_keypoints) {
  std::vector<uint32_t> matched;
  size_t anchors = 0;
  for (uint32_t id = 0; id < k.points.size(); ++id) {
    if (k.kept_anchor[id])
      ++anchors;
    else if (k.kept_match[id])
      matched.push_back(id);
  }
  std::vector<cv::Point2f> points;
  std::vector<double> score;
  for (uint32_t id : matched) {
    points.push_back(k.points[id]);
    score.push_back(k.score[id]);
  }
  const int room = max_keypoints > 0 ? std::max(1, max_keypoints - static_cast<int>(anchors)) : 0;
  const std::vector<uint32_t> chosen = SelectKeypoints(points, score, size, room);
  std::vector<char> keep(k.kept_anchor.begin(), k.kept_anchor.end());
  for (size_t i = 0; i < matched.size(); ++i)
    if (chosen[i] != kDroppedKeypoint) keep[matched[i]] = 1;
  std::vector<uint32_t> new_id(k.points.size(), kDroppedKeypoint);
  uint32_t next = 0;
  for (size_t id = 0; id < k.points.size(); ++id)
    if (keep[id]) new_id[id] = next++;
  return new_id;
}

// The keypoints table, one image at a time: every pair's points of that image become its
// keypoints (MergedKeypoints or AnchoredKeypoints), at most max_keypoints of them kept
// (SelectKeypoints or SelectAnchored); each pair side's keypoint ids (kDroppedKeypoint for a
// keypoint left out) go to the temporary table eto_assign. Returns the keypoints written for
// each image (eto's pixels), in the order of `images` (their ids).
std::vector<std::vector<cv::Point2f>> WriteKeypoints(MatchDatabase& db,
                                                     const std::vector<StoredImage>& images,
                                                     const ImageIds& id_of,
                                                     const ColmapOptions& o) {
  auto& sql = db.sql();
  sql.exec(
      "CREATE TEMP TABLE IF NOT EXISTS eto_assign (name0 TEXT, name1 TEXT, side INTEGER, "
      "ids BLOB, PRIMARY KEY (name0, name1, side)); DELETE FROM temp.eto_assign;");
  SQLite::Statement assign(sql, "INSERT INTO temp.eto_assign VALUES (?, ?, ?, ?)");
  SQLite::Statement keypoints(sql, "INSERT INTO keypoints VALUES (?, ?, 2, ?)");
  const bool anchored = o.tracks == Tracks::kAnchored;
  const KeptAnchors kept_anchors =
      anchored ? SelectAnchors(db, images, o.max_keypoints) : KeptAnchors{};
  std::vector<std::vector<cv::Point2f>> written;
  written.reserve(images.size());
  for (const auto& im : images) {
    const cv::Size size(im.width, im.height);
    ImageKeypoints k = anchored ? AnchoredKeypoints(db, im.name, o.MergeRadius(), kept_anchors)
                                : MergedKeypoints(db, im.name, o.MergeRadius());
    const std::vector<uint32_t> new_id =
        anchored ? SelectAnchored(k, size, o.max_keypoints)
                 : SelectKeypoints(k.points, k.score, size, o.max_keypoints);
    for (auto& s : k.sides) {
      for (auto& id : s.ids) id = new_id[id];
      assign.bind(1, s.pair.name0);
      assign.bind(2, s.pair.name1);
      assign.bind(3, s.side);
      BindVector(assign, 4, s.ids);
      assign.exec();
      assign.reset();
    }
    std::vector<float> xy;
    xy.reserve(k.points.size() * 2);
    std::vector<cv::Point2f>& kept = written.emplace_back();
    for (size_t id = 0; id < k.points.size(); ++id) {
      if (new_id[id] == kDroppedKeypoint) continue;
      kept.push_back(k.points[id]);
      xy.push_back(static_cast<float>(k.points[id].x + kColmapPixelOffset));
      xy.push_back(static_cast<float>(k.points[id].y + kColmapPixelOffset));
    }
    const auto count = static_cast<int64_t>(xy.size() / 2);
    keypoints.bind(1, id_of.at(im.name));
    keypoints.bind(2, count);
    BindVector(keypoints, 3, xy);
    keypoints.exec();
    keypoints.reset();
  }
  return written;
}

// A pair's matches as COLMAP keypoint-id rows, one-to-one (the most confident match of a
// merged keypoint wins), in COLMAP's image order; p0 / p1 the matching points in eto's order.
struct OneToOne {
  std::vector<uint32_t> rows;  // id0, id1, id0, id1, ...
  std::vector<cv::Point2f> p0, p1;
};

OneToOne OneToOneMatches(const Matches& m, const std::vector<uint32_t> (&ids)[2], bool swap) {
  OneToOne out;
  for (size_t i : OneToOneIndices(m.confidence, ids[0], ids[1])) {
    const uint32_t k0 = ids[0][i], k1 = ids[1][i];
    out.rows.push_back(swap ? k1 : k0);
    out.rows.push_back(swap ? k0 : k1);
    out.p0.push_back(m.keypoints0[i]);
    out.p1.push_back(m.keypoints1[i]);
  }
  return out;
}

// The two-view geometry COLMAP's mapper starts from: the inlier rows of a RANSAC fundamental
// matrix and F in COLMAP's pixels, or nothing when the pair does not verify.
struct Verified {
  std::vector<uint32_t> inliers;
  std::vector<double> F_column_major;
};

std::optional<Verified> VerifyPair(const OneToOne& pair, bool swap, const ColmapOptions& o,
                                   int min_inliers) {
  if (static_cast<int>(pair.p0.size()) < min_inliers) return std::nullopt;
  cv::Mat mask;
  cv::Mat F = cv::findFundamentalMat(swap ? pair.p1 : pair.p0, swap ? pair.p0 : pair.p1,
                                     cv::FM_RANSAC, o.ransac_px, o.ransac_confidence, mask);
  if (F.rows != 3 || F.cols != 3) return std::nullopt;  // degenerate, or several solutions
  Verified v;
  for (int i = 0; i < mask.rows; ++i) {
    if (!mask.at<uchar>(i)) continue;
    v.inliers.push_back(pair.rows[2 * i]);
    v.inliers.push_back(pair.rows[2 * i + 1]);
  }
  const size_t inliers = v.inliers.size() / 2;
  if (static_cast<int>(inliers) < min_inliers ||
      static_cast<double>(inliers) < o.min_inlier_ratio * static_cast<double>(pair.p0.size()))
    return std::nullopt;
  // F in COLMAP's pixels (eto's shifted by +0.5: F_c = T^-T F T^-1, T the shift), stored
  // column-major like COLMAP's Eigen matrices.
  const cv::Matx33d T(1, 0, kColmapPixelOffset, 0, 1, kColmapPixelOffset, 0, 0, 1);
  const cv::Matx33d Fc = T.inv().t() * cv::Matx33d(F) * T.inv();
  v.F_column_major.resize(9);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) v.F_column_major[c * 3 + r] = Fc(r, c);
  return v;
}

// The tracks of two_view_geometries' matches; keypoints[i]: the keypoints of image id i + 1.
TrackGraph VerifiedTracks(SQLite::Database& sql, const std::vector<uint32_t>& keypoints) {
  TrackGraph graph(keypoints);
  SQLite::Statement rows(sql, "SELECT pair_id, data FROM two_view_geometries");
  while (rows.executeStep()) {
    const auto [id0, id1] = ColmapPairImages(rows.getColumn(0).getInt64());
    const std::vector<uint32_t> m = ReadIds(rows.getColumn(1));
    for (size_t i = 0; i + 1 < m.size(); i += 2)
      graph.Join(static_cast<size_t>(id0 - 1), m[i], static_cast<size_t>(id1 - 1), m[i + 1]);
  }
  return graph;
}

// Rewrites each pair of two_view_geometries to the rows `keep` returns for it (id0, id1: its
// COLMAP image ids; rows: id0's keypoint, id1's keypoint, ...), deleting the pairs left with
// none. Returns the matches left out.
template <typename Keep>
size_t RewriteVerifiedPairs(SQLite::Database& sql, Keep keep) {
  std::vector<int64_t> pair_ids;
  {
    SQLite::Statement q(sql, "SELECT pair_id FROM two_view_geometries ORDER BY pair_id");
    while (q.executeStep()) pair_ids.push_back(q.getColumn(0).getInt64());
  }
  SQLite::Statement read(sql, "SELECT data FROM two_view_geometries WHERE pair_id = ?");
  SQLite::Statement update(sql,
                           "UPDATE two_view_geometries SET rows = ?, data = ? WHERE pair_id = ?");
  SQLite::Statement remove(sql, "DELETE FROM two_view_geometries WHERE pair_id = ?");
  size_t left_out = 0;
  for (const int64_t pair_id : pair_ids) {
    const auto [id0, id1] = ColmapPairImages(pair_id);
    read.bind(1, pair_id);
    ETO_CHECK(read.executeStep(), "pair {} vanished", pair_id);
    const std::vector<uint32_t> m = ReadIds(read.getColumn(0));
    read.reset();
    const std::vector<uint32_t> kept = keep(id0, id1, m);
    if (kept.size() == m.size()) continue;
    left_out += (m.size() - kept.size()) / 2;
    if (kept.empty()) {
      remove.bind(1, pair_id);
      remove.exec();
      remove.reset();
      continue;
    }
    update.bind(1, static_cast<int64_t>(kept.size() / 2));
    BindVector(update, 2, kept);
    update.bind(3, pair_id);
    update.exec();
    update.reset();
  }
  return left_out;
}

// The rows (id0's keypoint, id1's keypoint, ...) of the matches i of `rows` for which keep(i).
template <typename Keep>
std::vector<uint32_t> KeptRows(const std::vector<uint32_t>& rows, Keep keep) {
  std::vector<uint32_t> kept;
  kept.reserve(rows.size());
  for (size_t i = 0; 2 * i + 1 < rows.size(); ++i) {
    if (!keep(i)) continue;
    kept.push_back(rows[2 * i]);
    kept.push_back(rows[2 * i + 1]);
  }
  return kept;
}

// Leaves out of two_view_geometries the matches on a conflicted keypoint of `graph` (after
// Analyse), and the pairs left with none. Returns the matches left out.
size_t SplitInconsistentTracks(SQLite::Database& sql, const TrackGraph& graph) {
  return RewriteVerifiedPairs(sql, [&](int64_t id0, int64_t id1, const std::vector<uint32_t>& m) {
    return KeptRows(m, [&](size_t i) {
      return !graph.Conflicted(static_cast<size_t>(id0 - 1), m[2 * i]) &&
             !graph.Conflicted(static_cast<size_t>(id1 - 1), m[2 * i + 1]);
    });
  });
}

// Keeps at most `max_matches` of each verified pair's matches (SelectKeypoints over the first
// image's keypoints, ranked by the length of their track in `graph`, after Analyse; ties: the
// more confident, which the rows list first). Returns the matches left out.
size_t CapVerifiedPairs(SQLite::Database& sql, const TrackGraph& graph,
                        const std::vector<std::vector<cv::Point2f>>& keypoints,
                        const std::vector<StoredImage>& images, int max_matches) {
  return RewriteVerifiedPairs(sql, [&](int64_t id0, int64_t, const std::vector<uint32_t>& m) {
    const size_t n = m.size() / 2, image = static_cast<size_t>(id0 - 1);
    if (n <= static_cast<size_t>(max_matches)) return m;
    std::vector<cv::Point2f> points(n);
    std::vector<double> length(n);
    for (size_t i = 0; i < n; ++i) {
      points[i] = keypoints[image][m[2 * i]];
      length[i] = graph.Length(image, m[2 * i]);
    }
    const std::vector<uint32_t> ids = SelectKeypoints(
        points, length, cv::Size(images[image].width, images[image].height), max_matches);
    return KeptRows(m, [&](size_t i) { return ids[i] != kDroppedKeypoint; });
  });
}

}  // namespace

ColmapSummary WriteColmapTables(MatchDatabase& db, const ColmapOptions& o) {
  o.Check();
  auto& sql = db.sql();
  const auto images = db.Images();
  ImageIds id_of;
  for (size_t i = 0; i < images.size(); ++i) id_of[images[i].name] = static_cast<int64_t>(i + 1);
  if (o.single_camera && !images.empty()) {
    for (const auto& im : images)
      ETO_REQUIRE(im.width == images[0].width && im.height == images[0].height,
                  "one camera for all images needs one image size, but '{}' is {}x{} and '{}' "
                  "is {}x{}",
                  images[0].name, images[0].width, images[0].height, im.name, im.width, im.height);
  }

  ColmapSummary summary;
  summary.min_inliers = o.min_inliers > 0 ? o.min_inliers : MinInliers(db.Matcher());
  summary.min_inlier_ratio = o.min_inlier_ratio;
  summary.max_keypoints = o.max_keypoints >= 0 ? o.max_keypoints : MaxKeypoints(db.Matcher());
  ColmapOptions resolved = o;
  resolved.max_keypoints = summary.max_keypoints;
  SQLite::Transaction t(sql);
  sql.exec(
      "DELETE FROM two_view_geometries; DELETE FROM matches; DELETE FROM descriptors; "
      "DELETE FROM keypoints; DELETE FROM images; DELETE FROM cameras; "
      "DELETE FROM sqlite_sequence WHERE name IN ('cameras', 'images');");
  WriteCamerasAndImages(sql, images, o);
  summary.images = images.size();
  const std::vector<std::vector<cv::Point2f>> points = WriteKeypoints(db, images, id_of, resolved);
  std::vector<uint32_t> keypoints;
  for (const auto& p : points) keypoints.push_back(static_cast<uint32_t>(p.size()));
  summary.keypoints = std::accumulate(keypoints.begin(), keypoints.end(), size_t{0});

  // Matches (one-to-one, the most confident first) and their verification.
  SQLite::Statement ids_of(sql,
                           "SELECT side, ids FROM temp.eto_assign WHERE name0 = ? AND name1 = ? "
                           "ORDER BY side");
  SQLite::Statement match(sql, "INSERT INTO matches VALUES (?, ?, 2, ?)");
  SQLite::Statement geometry(sql,
                             "INSERT INTO two_view_geometries (pair_id, rows, cols, data, config, "
                             "F) VALUES (?, ?, 2, ?, ?, ?)");
  // Pairs are verified a batch at a time on all threads (RANSAC is most of the tables' time),
  // then written in their order.
  struct Pending {
    int64_t pair_id;
    bool swap;
    OneToOne one;
    std::optional<Verified> verified;
  };
  std::vector<Pending> batch;
  const auto flush = [&] {
    ParallelChunks(static_cast<int64_t>(batch.size()), 1, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i)
        batch[i].verified = VerifyPair(batch[i].one, batch[i].swap, o, summary.min_inliers);
    });
    for (const Pending& p : batch) {
      match.bind(1, p.pair_id);
      match.bind(2, static_cast<int64_t>(p.one.rows.size() / 2));
      BindVector(match, 3, p.one.rows);
      match.exec();
      match.reset();
      ++summary.pairs;
      if (!p.verified) continue;
      geometry.bind(1, p.pair_id);
      geometry.bind(2, static_cast<int64_t>(p.verified->inliers.size() / 2));
      BindVector(geometry, 3, p.verified->inliers);
      geometry.bind(4, kColmapUncalibrated);
      BindVector(geometry, 5, p.verified->F_column_major);
      geometry.exec();
      geometry.reset();
    }
    batch.clear();
  };
  db.ForEachPair([&](const ImagePair& pair, const Matches& m) {
    ids_of.bind(1, pair.name0);
    ids_of.bind(2, pair.name1);
    std::vector<uint32_t> ids[2];
    while (ids_of.executeStep()) ids[ids_of.getColumn(0).getInt()] = ReadIds(ids_of.getColumn(1));
    ids_of.reset();
    ETO_CHECK(ids[0].size() == m.size() && ids[1].size() == m.size(),
              "keypoint ids missing for pair {} {}", pair.name0, pair.name1);
    const int64_t id0 = id_of.at(pair.name0), id1 = id_of.at(pair.name1);
    const bool swap = id0 > id1;
    batch.push_back({ColmapPairId(id0, id1), swap, OneToOneMatches(m, ids, swap), std::nullopt});
    if (batch.size() == 64) flush();
  });
  flush();
  sql.exec("DELETE FROM temp.eto_assign");

  TrackGraph graph = VerifiedTracks(sql, keypoints);
  summary.tracks = graph.Analyse();
  if (o.split_inconsistent_tracks) summary.split_matches = SplitInconsistentTracks(sql, graph);
  summary.max_pair_matches =
      o.max_pair_matches >= 0 ? o.max_pair_matches : MaxPairMatches(db.Matcher());
  if (summary.max_pair_matches > 0) {
    if (o.split_inconsistent_tracks) {  // the tracks the split left
      graph = VerifiedTracks(sql, keypoints);
      graph.Analyse();
    }
    summary.capped_matches = CapVerifiedPairs(sql, graph, points, images, summary.max_pair_matches);
  }
  summary.verified_pairs = static_cast<size_t>(
      sql.execAndGet("SELECT COUNT(*) FROM two_view_geometries WHERE rows > 0").getInt64());
  summary.verified_matches = static_cast<size_t>(
      sql.execAndGet("SELECT COALESCE(SUM(rows), 0) FROM two_view_geometries").getInt64());
  t.commit();
  return summary;
}

}  // namespace eto::batch
