// Validation of a network during training (OpenCV's RANSAC fits the homographies): not part
// of the torch-only build.
#include <limits>
#include <map>

#include "eto/data/ground_truth.h"

#include "eto/eval/metrics.h"
#include "eto/geometry/homography.h"
#include "eto/matching/eto_matcher.h"
#include "eto/model/image_tensor.h"
#include "eto/train/trainer.h"

namespace eto::train {

namespace {

// |target - p1| of each match under a layered ground truth; a match whose source has no
// true target (hidden, on the layer edge, outside image 1) counts as wrong (infinite error).
std::vector<double> LayeredErrors(const data::GroundTruth& gt, int64_t b, int64_t batch,
                                  const Matches& m) {
  std::vector<double> errors;
  if (m.keypoints0.empty()) return errors;
  std::vector<float> p;
  for (const auto& k : m.keypoints0) p.insert(p.end(), {k.x, k.y});
  const int64_t n = static_cast<int64_t>(m.keypoints0.size());
  const auto points = torch::from_blob(p.data(), {1, n, 2}, torch::kFloat).expand({batch, n, 2});
  const auto [q, valid] = gt.Map(points.contiguous());
  const auto qb = q[b].to(torch::kCPU, torch::kFloat).contiguous();
  const auto vb = valid[b].to(torch::kCPU).contiguous();
  const auto qa = qb.accessor<float, 2>();
  const auto va = vb.accessor<bool, 1>();
  for (int64_t i = 0; i < n; ++i) {
    errors.push_back(va[i] ? std::hypot(qa[i][0] - m.keypoints1[i].x, qa[i][1] - m.keypoints1[i].y)
                           : std::numeric_limits<double>::infinity());
  }
  return errors;
}

// Image b of a batch [B, C, H, W] in [0, 1] as a gray CV_32F image (for patch alignment).
cv::Mat GrayImage(const torch::Tensor& images, int64_t b) {
  const auto g = images[b].mean(0).to(torch::kCPU, torch::kFloat).contiguous();
  return cv::Mat(static_cast<int>(g.size(0)), static_cast<int>(g.size(1)), CV_32F,
                 g.data_ptr<float>())
      .clone();
}

}  // namespace

nlohmann::json Validate(model::EtoNetwork& net, const data::PhotoCollection& photos,
                        const TrainConfig& c, double foreground,
                        const PatchAlignmentOptions* alignment, uint64_t seed) {
  const bool was_training = net->is_training();
  net->eval();
  torch::NoGradGuard no_grad;
  const torch::Device device(c.device);
  const std::array<int64_t, 2> size{c.pairs.height, c.pairs.width};
  std::vector<double> corner, point;
  double matches = 0;
  // Single-homography pairs whatever the recipe trains on (unless asked otherwise): the
  // figures stay comparable across recipes.
  data::PairOptions pairs = c.pairs;
  pairs.foreground.probability = foreground;
  std::map<std::string, double> batch_metrics;
  int batches = 0;
  for (int first = 0; first < c.validation_pairs; first += 4) {
    std::vector<int64_t> idx;
    for (int i = first; i < std::min(first + 4, c.validation_pairs); ++i) idx.push_back(i);
    const auto batch = data::MakePairs(photos, true, idx, seed, pairs, device);
    const auto out = net->forward(model::NormaliseImages(batch.image0),
                                  model::NormaliseImages(batch.image1), size, size);
    const std::unique_ptr<data::GroundTruth> gt = data::PairGroundTruth(batch);
    // The training batches' metrics (cell accuracy, unit error, segmentation, windows) on
    // these pairs, of every part the network ran (a coarse-only network has no fine ones).
    for (const auto& [name, value] :
         ComputeLosses(out, *gt, size, net->config(), Stage::kEndToEnd, c.loss).metrics)
      batch_metrics[name] += value;
    ++batches;
    for (size_t b = 0; b < idx.size(); ++b) {
      const auto bi = static_cast<int64_t>(b);
      const Matches m = alignment ? model::FinalMatches(out, bi, GrayImage(batch.image0, bi),
                                                        GrayImage(batch.image1, bi), alignment)
                                  : model::KeptMatches(out, bi);
      const auto& p0 = m.keypoints0;
      const auto& p1 = m.keypoints1;
      const auto Hd = batch.H[b].to(torch::kCPU, torch::kDouble).contiguous();
      const cv::Matx33d H_gt(Hd.data_ptr<double>());
      matches += p0.size();
      // Point accuracy under the pair's own ground truth (each layer its homography); the
      // corner error is the background's (the one global H; a foreground is outliers to it).
      point.push_back(FractionBelow(
          batch.mask0.defined()
              ? LayeredErrors(*gt, static_cast<int64_t>(b), static_cast<int64_t>(idx.size()), m)
              : TransferErrors(H_gt, p0, p1),
          1.0));
      const auto fit = EstimateHomography(p0, p1, HomographyOptions{});
      corner.push_back(fit ? MeanCornerError(fit->H, H_gt, {c.pairs.width, c.pairs.height})
                           : std::numeric_limits<double>::infinity());
    }
  }
  if (was_training) net->train();
  double mean_point = 0;
  for (double p : point) mean_point += p;
  const double n = static_cast<double>(corner.size());
  nlohmann::json averaged = nlohmann::json::object();
  for (const auto& [name, sum] : batch_metrics) averaged[name] = sum / std::max(1, batches);
  return {{"pairs", corner.size()},
          {"foreground", foreground},
          {"batch_metrics", averaged},
          {"corner_acc_1", 100 * FractionBelow(corner, 1)},
          {"corner_acc_3", 100 * FractionBelow(corner, 3)},
          {"corner_acc_5", 100 * FractionBelow(corner, 5)},
          {"median_corner_err_px", std::min(1e6, Median(corner))},
          {"point_acc_1px", 100 * mean_point / n},
          {"mean_matches", matches / n}};
}

}  // namespace eto::train
