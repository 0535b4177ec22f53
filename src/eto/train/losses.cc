#include "eto/train/losses.h"

#include <tuple>

#include "eto/model/grid.h"
#include "eto/model/hypothesis_geometry.h"
#include "eto/model/refinement.h"
#include "eto/model/segmentation.h"
#include "eto/util/check.h"

namespace eto::train {

namespace {

using model::kCoarseStride;

// Mean of `values` where `mask`, 0 (with a graph) when the mask is empty.
torch::Tensor MaskedMean(const torch::Tensor& values, const torch::Tensor& mask) {
  const auto m = mask.to(values.scalar_type());
  return (values * m).sum() / m.sum().clamp_min(1.0);
}

// Binary focal loss on probabilities p for targets t in {0, 1}.
torch::Tensor Focal(const torch::Tensor& logits, const torch::Tensor& target, double gamma) {
  const auto p = torch::sigmoid(logits);
  const auto logp = torch::nn::functional::logsigmoid(logits);
  const auto log1mp = torch::nn::functional::logsigmoid(-logits);
  return -(target * (1 - p).pow(gamma) * logp + (1 - target) * p.pow(gamma) * log1mp);
}

// Whether the confidence terms train on this truth (LossOptions::sparse_confidence).
bool TrainsConfidence(bool complete, const LossOptions& o) {
  return complete || o.sparse_confidence;
}

// L_r (RefinementLoss): L2 between the refined and the true target inside the window, and a
// BCE on the fine confidence (unless `confidence` is false); gt_unit / unit_valid: the true
// targets of the refined sources. The middle refinement (no confidence) gets the same position
// term under its own weight and scale; its logged names start with "mid_".
void RefinementLoss(const model::Refined& r, const torch::Tensor& gt_unit,
                    const torch::Tensor& unit_valid, const LossOptions& o, bool middle,
                    bool confidence, LossTerms& terms, torch::Tensor& total) {
  const double half = (r.offsets.abs().max().item<double>());
  const auto in_window = ((gt_unit - r.centre).abs() <= half).all(-1) & unit_valid;  // [B, N2]
  const auto err = (r.P_t - gt_unit).norm(2, -1);                                    // [B, N2]
  const double scale = middle ? o.mid_scale_px : o.refine_scale_px;
  const double w_pos = middle ? o.w_mid_position : o.w_refine_position;
  const std::string prefix = middle ? "mid_" : "";
  const auto l_rpos = MaskedMean((err / scale).pow(2), in_window);
  total = total + w_pos * l_rpos;
  terms.parts[middle ? "mid_position" : "refine_position"] = w_pos * l_rpos.item<double>();
  // Heat-map term (ours): cross-entropy between the heat map and the bilinear split of the
  // true target over its nearest window cells, so the mass gathers at the truth (one mode)
  // instead of only averaging to it.
  const double w_heat = middle ? o.w_mid_heatmap : o.w_refine_heatmap;
  const auto split = model::WindowTargetDistribution(gt_unit - r.centre, r.offsets, r.stride);
  terms.metrics[prefix + "heat_at_truth"] =  // logged either way
      MaskedMean(HeatMassAtTruth(r.weights, split), in_window).item<double>();
  if (w_heat > 0) {
    const auto l_heat = MaskedMean(HeatmapCrossEntropy(r.weights, split), in_window);
    total = total + w_heat * l_heat;
    terms.parts[prefix + "heatmap"] = w_heat * l_heat.item<double>();
  }
  if (r.conf.defined() && confidence) {
    const auto positive =
        (in_window & (err.detach() < o.fine_positive_px)).to(r.conf.scalar_type());
    const auto l_rconf = MaskedMean(
        torch::nn::functional::binary_cross_entropy(
            r.conf.clamp(1e-6, 1 - 1e-6), positive,
            torch::nn::functional::BinaryCrossEntropyFuncOptions().reduction(torch::kNone)),
        unit_valid);
    total = total + o.w_refine_confidence * l_rconf;
    terms.parts[prefix + "refine_confidence"] = o.w_refine_confidence * l_rconf.item<double>();
  }
  terms.metrics[prefix + "fine_err_px"] = MaskedMean(err.detach(), in_window).item<double>();
  terms.metrics[prefix + "fine_in_window"] =
      MaskedMean(in_window.to(torch::kFloat), unit_valid).item<double>();
}

// The LoFTR-style base8 variants: the coarse loss is the negative log of the dual-softmax
// confidence at the true 1/8 target cell of every source cell whose true target lies in
// image 1 (LoFTR's cross-entropy form); the basic refinement gets the same L_r as above.
LossTerms Base8Losses(const model::NetworkOutput& out, const data::GroundTruth& gt,
                      std::array<int64_t, 2> size, bool coarse, bool fine, const LossOptions& o) {
  LossTerms terms;
  torch::Tensor total = torch::zeros({}, out.base8_conf.options());
  const auto [gt_pt, valid] = gt.Map(out.P_s);  // [B, N0, 2], [B, N0]
  if (coarse) {
    const int64_t h1 = size[0] / model::kMiddleStride, w1 = size[1] / model::kMiddleStride;
    const auto col =
        torch::floor((gt_pt.select(-1, 0) + 0.5) / model::kMiddleStride).to(torch::kLong);
    const auto row =
        torch::floor((gt_pt.select(-1, 1) + 0.5) / model::kMiddleStride).to(torch::kLong);
    const auto inside = valid & (col >= 0) & (col < w1) & (row >= 0) & (row < h1);
    const auto index = (row.clamp(0, h1 - 1) * w1 + col.clamp(0, w1 - 1)).unsqueeze(-1);
    const auto p = torch::gather(out.base8_conf, 2, index).squeeze(-1);
    const auto l_cls = MaskedMean(-torch::log(p.clamp_min(1e-6)), inside);
    total = total + o.w_classify * l_cls;
    terms.parts["classify"] = o.w_classify * l_cls.item<double>();
    const auto exact = (std::get<1>(out.base8_conf.max(2)).unsqueeze(-1) == index).squeeze(-1);
    terms.metrics["cell_exact"] = MaskedMean(exact.to(torch::kFloat), inside).item<double>();
  }
  if (fine && out.refined.P_t.defined())
    RefinementLoss(out.refined, gt_pt, valid, o, false, TrainsConfidence(gt.Complete(), o), terms,
                   total);
  terms.total = total;
  return terms;
}

}  // namespace

torch::Tensor HeatmapCrossEntropy(const torch::Tensor& weights, const torch::Tensor& split) {
  return -(split * torch::log(weights.clamp_min(1e-6))).sum(-1);
}

torch::Tensor HeatMassAtTruth(const torch::Tensor& weights, const torch::Tensor& split) {
  return (weights.detach() * (split > 0).to(weights.scalar_type())).sum(-1);
}

Stage ParseStage(const std::string& name) {
  if (name == "coarse") return Stage::kCoarse;
  if (name == "fine") return Stage::kFine;
  if (name == "end2end") return Stage::kEndToEnd;
  throw InvalidInput(fmt::format("unknown stage '{}'; use coarse, fine or end2end", name));
}

std::string ToString(Stage s) {
  return s == Stage::kCoarse ? "coarse" : s == Stage::kFine ? "fine" : "end2end";
}

void LossOptions::Check() const {
  ETO_REQUIRE(w_classify >= 0 && w_position >= 0 && w_confidence >= 0 && w_segmentation >= 0 &&
                  w_refine_position >= 0 && w_refine_confidence >= 0 && w_mid_position >= 0 &&
                  w_refine_heatmap >= 0 && w_mid_heatmap >= 0,
              "loss weights must be >= 0");
  ETO_REQUIRE(theta1_cells >= 0, "theta1_cells must be >= 0");
  ETO_REQUIRE(position_scale_px > 0 && refine_scale_px > 0 && mid_scale_px > 0,
              "loss scales must be > 0");
  ETO_REQUIRE(trim >= 0 && trim < 1, "trim must be in [0, 1)");
  ETO_REQUIRE(seg_positive_px > 0 && seg_negative_px >= seg_positive_px,
              "need 0 < seg_positive_px <= seg_negative_px");
  ETO_REQUIRE(fine_positive_px > 0 && focal_gamma >= 0, "fine_positive_px > 0, focal_gamma >= 0");
}

namespace {

// The ground truth every term of the base32 losses reads: the true target of each coarse
// cell and of each unit anchor, and each unit's error under its 9 candidate hypotheses.
struct CellTruth {
  torch::Tensor gt_row, gt_col, cell_valid, cell_dist;  // [B, N0]
  torch::Tensor near, far;                              // [B, N0]: within theta_1 cells or not
  torch::Tensor gt_unit, unit_valid;                    // [B, N2, 2], [B, N2]
  torch::Tensor errors, cand_valid;                     // [B, N2, 9]
  torch::Tensor unit_near;                              // [B, N2]: its own cell is near
  int64_t w1 = 0;                                       // 1/32 columns of image 1
  bool complete = true;                                 // data::GroundTruth::Complete
};

CellTruth MapTruth(const model::NetworkOutput& out, const data::GroundTruth& gt,
                   std::array<int64_t, 2> size, const LossOptions& o) {
  const auto& hyp = out.hypotheses;
  const auto& seg = out.segmented;
  CellTruth t;
  t.complete = gt.Complete();
  const int64_t B = hyp.c_s.size(0);
  t.w1 = (size[1] + kCoarseStride - 1) / kCoarseStride;
  const auto [gt_cell, cell_valid] = gt.Map(hyp.c_s);  // [B, N0, 2], [B, N0]
  t.cell_valid = cell_valid;
  t.gt_col = torch::floor((gt_cell.select(-1, 0) + 0.5) / kCoarseStride).to(torch::kLong);
  t.gt_row = torch::floor((gt_cell.select(-1, 1) + 0.5) / kCoarseStride).to(torch::kLong);
  const auto best_row = torch::div(hyp.best, t.w1, "floor"), best_col = hyp.best % t.w1;
  t.cell_dist = torch::maximum((best_row - t.gt_row).abs(), (best_col - t.gt_col).abs());
  t.near = cell_valid & (t.cell_dist <= o.theta1_cells);
  t.far = cell_valid & ~t.near;
  std::tie(t.gt_unit, t.unit_valid) = gt.Map(seg.P_s);
  const int64_t N2 = seg.P_s.size(1);
  t.errors = (model::CandidateTargets(hyp, seg) - t.gt_unit.unsqueeze(2)).norm(2, -1);
  t.cand_valid = seg.cand_valid.unsqueeze(0).expand({B, N2, 9});
  // Units inherit the near / far decision of their own coarse cell.
  const auto own_cell = seg.cand_cell.select(1, model::kOwnCandidate).unsqueeze(0).expand({B, N2});
  t.unit_near = torch::gather(t.near, 1, own_cell) & t.unit_valid;
  return t;
}

constexpr double kInf = 1e9;

// L_H (paper Eq. for the hypothesis loss): classification of the target cell where the
// predicted cell is far from the truth, the best-of-9 correspondence error where it is near,
// and the hypothesis confidence c_i.
torch::Tensor HypothesisLoss(const model::Hypotheses& hyp, const CellTruth& t, const LossOptions& o,
                             LossTerms& terms) {
  // Classification: NLL of the true target cell (stronger gradients than 1 - p at the start).
  const auto gt_index = (t.gt_row.clamp(0, 1 << 20) * t.w1 + t.gt_col.clamp(0, 1 << 20))
                            .clamp(0, hyp.logits.size(2) - 1);
  const auto logp = torch::log_softmax(hyp.logits, -1);
  const auto nll = -torch::gather(logp, 2, gt_index.unsqueeze(-1)).squeeze(-1);
  const auto l_cls = MaskedMean(nll, t.far);
  // Correspondence: best of the 9 hypotheses, non-centre errors x2, trimmed.
  auto weighted = t.errors / o.position_scale_px;
  const auto factor = torch::full({9}, 2.0, weighted.options())
                          .index_fill_(0, torch::tensor({model::kOwnCandidate}), 1.0);
  weighted = (weighted * factor).masked_fill(~t.cand_valid, kInf);
  const auto best = std::get<0>(weighted.min(-1));  // [B, N2]
  auto keep = t.unit_near;
  if (o.trim > 0 && keep.any().item<bool>()) {
    const auto vals = best.masked_select(keep).detach();
    const int64_t k = std::max<int64_t>(1, static_cast<int64_t>((1 - o.trim) * vals.numel()));
    const double cut = std::get<0>(vals.kthvalue(k)).item<double>();
    keep = keep & (best <= cut);
  }
  const auto l_pos = MaskedMean(best.pow(2), keep);
  // Confidence c_i: a cell with a true match whose predicted cell is near it. Under sparse
  // truth only the cells whose truth is known are labelled (an unknown cell is no negative).
  const auto bce = torch::nn::functional::binary_cross_entropy(
      hyp.conf.clamp(1e-6, 1 - 1e-6), t.near.to(hyp.conf.scalar_type()),
      torch::nn::functional::BinaryCrossEntropyFuncOptions().reduction(torch::kNone));
  // With sparse_confidence false, sparse truth trains no confidence at all.
  const auto l_conf = !TrainsConfidence(t.complete, o) ? torch::zeros({}, bce.options())
                      : t.complete                     ? bce.mean()
                                                       : MaskedMean(bce, t.cell_valid);
  terms.parts["classify"] = o.w_classify * l_cls.item<double>();
  terms.parts["position"] = o.w_position * l_pos.item<double>();
  terms.parts["confidence"] = o.w_confidence * l_conf.item<double>();
  const auto exact = t.cell_valid & (t.cell_dist == 0);
  terms.metrics["cell_exact"] = MaskedMean(exact.to(torch::kFloat), t.cell_valid).item<double>();
  terms.metrics["cell_near"] = MaskedMean(t.near.to(torch::kFloat), t.cell_valid).item<double>();
  const auto own_err = t.errors.select(-1, model::kOwnCandidate).detach();
  terms.metrics["unit_err_px"] = MaskedMean(own_err, t.unit_near).item<double>();
  return o.w_classify * l_cls + o.w_position * l_pos + o.w_confidence * l_conf;
}

// L_s: focal loss on the 9 candidate scores of each unit; positive = the candidate with the
// least error if under seg_positive_px, negatives = those over seg_negative_px.
torch::Tensor SegmentationLoss(const model::Segmented& seg, const CellTruth& t,
                               const LossOptions& o, LossTerms& terms) {
  const auto e = t.errors.detach().masked_fill(~t.cand_valid, kInf);
  const auto [min_err, argmin] = e.min(-1);
  auto target = torch::zeros_like(e);
  target.scatter_(-1, argmin.unsqueeze(-1), 1.0);
  const auto positive = target.to(torch::kBool) & (min_err < o.seg_positive_px).unsqueeze(-1);
  const auto negative = t.cand_valid & (e > o.seg_negative_px);
  const auto labelled = (positive | negative) & t.unit_valid.unsqueeze(-1);
  const auto scores = seg.scores.masked_fill(~t.cand_valid, 0.0);
  const auto l_seg =
      MaskedMean(Focal(scores, positive.to(scores.scalar_type()), o.focal_gamma), labelled);
  terms.parts["segmentation"] = o.w_segmentation * l_seg.item<double>();
  const auto has_positive = positive.any(-1) & t.unit_valid;
  terms.metrics["seg_pick_ok"] =
      MaskedMean(torch::gather(positive, 2, seg.pick.unsqueeze(-1)).squeeze(-1).to(torch::kFloat),
                 has_positive)
          .item<double>();
  // The same for always taking the unit's own cell (the "w/o segmentation" rule): the bar
  // the segmentation has to clear.
  terms.metrics["seg_own_ok"] =
      MaskedMean(positive.select(-1, model::kOwnCandidate).to(torch::kFloat), has_positive)
          .item<double>();
  // Where the choice matters (a unit whose own cell follows another motion) these differ:
  // the mean error of the picked, the own and the best candidate's hypothesis at each unit
  // with a true target, each capped at one coarse cell (32 px).
  const auto capped = e.clamp_max(static_cast<double>(kCoarseStride));
  const auto mean_at = [&](const torch::Tensor& err) {
    return MaskedMean(err, t.unit_valid).item<double>();
  };
  terms.metrics["seg_pick_err_px"] =
      mean_at(torch::gather(capped, 2, seg.pick.unsqueeze(-1)).squeeze(-1));
  terms.metrics["seg_own_err_px"] = mean_at(capped.select(-1, model::kOwnCandidate));
  terms.metrics["seg_best_err_px"] = mean_at(std::get<0>(capped.min(-1)));
  return o.w_segmentation * l_seg;
}

}  // namespace

LossTerms ComputeLosses(const model::NetworkOutput& out, const data::GroundTruth& gt,
                        std::array<int64_t, 2> size, const model::EtoConfig& config, Stage stage,
                        const LossOptions& o) {
  if (config.coarse == model::CoarseKind::kBase8)
    return Base8Losses(out, gt, size, stage != Stage::kFine, stage != Stage::kCoarse, o);
  LossTerms terms;
  torch::Tensor total = torch::zeros({}, out.hypotheses.c_s.options());
  const bool coarse = stage != Stage::kFine;
  const bool fine = stage != Stage::kCoarse;
  const CellTruth truth = MapTruth(out, gt, size, o);
  if (coarse) total = total + HypothesisLoss(out.hypotheses, truth, o, terms);
  if (fine && out.segmented.scores.defined())
    total = total + SegmentationLoss(out.segmented, truth, o, terms);
  if (fine && out.mid_refined.P_t.defined())
    RefinementLoss(out.mid_refined, truth.gt_unit, truth.unit_valid, o, true,
                   TrainsConfidence(truth.complete, o), terms, total);
  if (fine && out.refined.P_t.defined())
    RefinementLoss(out.refined, truth.gt_unit, truth.unit_valid, o, false,
                   TrainsConfidence(truth.complete, o), terms, total);
  terms.total = total;
  return terms;
}

}  // namespace eto::train
