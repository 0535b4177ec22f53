// Validation of a network during training (OpenCV's RANSAC fits the homographies): not part
// of the torch-only build.
#include <limits>

#include "eto/eval/metrics.h"
#include "eto/geometry/homography.h"
#include "eto/model/eto_matcher.h"
#include "eto/model/image_tensor.h"
#include "eto/train/trainer.h"

namespace eto::train {

nlohmann::json Validate(model::EtoNetwork& net, const data::PhotoCollection& photos,
                        const TrainConfig& c) {
  const bool was_training = net->is_training();
  net->eval();
  torch::NoGradGuard no_grad;
  const torch::Device device(c.device);
  const std::array<int64_t, 2> size{c.pairs.height, c.pairs.width};
  std::vector<double> corner, point;
  double matches = 0;
  constexpr uint64_t kValidationSeed = 0x5EED;
  // Single-homography pairs whatever the recipe trains on: corner accuracy needs one true H,
  // and the figures stay comparable across recipes.
  data::PairOptions pairs = c.pairs;
  pairs.foreground.probability = 0;
  for (int first = 0; first < c.validation_pairs; first += 4) {
    std::vector<int64_t> idx;
    for (int i = first; i < std::min(first + 4, c.validation_pairs); ++i) idx.push_back(i);
    const auto batch = data::MakePairs(photos, true, idx, kValidationSeed, pairs, device);
    const auto out = net->forward(model::NormaliseImages(batch.image0),
                                  model::NormaliseImages(batch.image1), size, size);
    for (size_t b = 0; b < idx.size(); ++b) {
      const Matches m = model::KeptMatches(out, static_cast<int64_t>(b));
      const auto& p0 = m.keypoints0;
      const auto& p1 = m.keypoints1;
      const auto Hd = batch.H[b].to(torch::kCPU, torch::kDouble).contiguous();
      const cv::Matx33d H_gt(Hd.data_ptr<double>());
      matches += p0.size();
      point.push_back(FractionBelow(TransferErrors(H_gt, p0, p1), 1.0));
      const auto fit = EstimateHomography(p0, p1, HomographyOptions{});
      corner.push_back(fit ? MeanCornerError(fit->H, H_gt, {c.pairs.width, c.pairs.height})
                           : std::numeric_limits<double>::infinity());
    }
  }
  if (was_training) net->train();
  double mean_point = 0;
  for (double p : point) mean_point += p;
  const double n = static_cast<double>(corner.size());
  return {{"pairs", corner.size()},
          {"corner_acc_1", 100 * FractionBelow(corner, 1)},
          {"corner_acc_3", 100 * FractionBelow(corner, 3)},
          {"corner_acc_5", 100 * FractionBelow(corner, 5)},
          {"median_corner_err_px", std::min(1e6, Median(corner))},
          {"point_acc_1px", 100 * mean_point / n},
          {"mean_matches", matches / n}};
}

}  // namespace eto::train
