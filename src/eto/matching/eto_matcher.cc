#include "eto/matching/eto_matcher.h"

#include "eto/matching/patch_alignment.h"
#include "eto/model/grid.h"
#include "eto/model/image_tensor.h"
#include "eto/model/layers.h"
#include "eto/model/weights.h"
#include "eto/util/check.h"
#include "eto/util/profile.h"

namespace eto::model {

namespace {

// An image padded for the network, and its backbone features.
struct NetworkFeatures : ImageFeatures {
  ResizedImage padded;
  BackboneFeatures features;
  size_t Bytes() const override {
    size_t n = ImageFeatures::Bytes() + padded.image.total() * padded.image.elemSize();
    const auto& d = features.decoder;
    for (const auto* t : {&features.f2, &features.f4, &features.f8, &features.f16, &features.f32,
                          &d.t16, &d.t8, &d.t4, &d.t2, &d.t2_anchors})
      if (t->defined()) n += t->numel() * t->element_size();
    return n;
  }
};

ResizedImage PadForNetwork(const cv::Mat& image) {
  ResizeOptions pad;
  pad.pad_multiple = kSizeMultiple;
  return ResizeImage(image, pad);
}

std::array<int64_t, 2> ValidSize(const ResizedImage& padded) {
  return {padded.valid_size.height, padded.valid_size.width};
}

class EtoMatcher final : public Matcher {
 public:
  explicit EtoMatcher(const MatcherOptions& options)
      : Matcher(options), device_(ParseDevice(options.device)) {
    ETO_REQUIRE(!options.model_path.empty(),
                "the eto method needs a model: pass --model FILE (a weights file; "
                "`eto model init` writes a randomly initialised one)");
    network_ = LoadWeights(options.model_path);
    network_->Apply(options.inference);
    network_->eval();
    FuseForInference(*network_);
    network_->to(device_);
    bf16_ = options.dtype == "bf16";
    // Once: batch matching's workers run the network from several threads at once.
    network_->SetBf16(bf16_);
  }

  std::string Name() const override { return "eto"; }

 protected:
  // The view search and the rewarp: the network's targets are precise once a pair is nearly
  // aligned (eto/matching/view_search.h, eto/matching/rewarp.h).
  bool StagesByDefault() const override { return true; }

  Matches MatchResized(const cv::Mat& image0, const cv::Mat& image1) override {
    return MatchWithNetwork(network_, image0, image1, device_, bf16_, Alignment());
  }

  std::shared_ptr<ImageFeatures> ExtractResized(ResizedImage resized) override {
    StageTimer timer("backbone");
    auto f = Padded(std::move(resized));
    torch::InferenceMode guard;
    f->features = network_->features(Tensor(*f));
    return f;
  }

  std::array<std::shared_ptr<ImageFeatures>, 2> ExtractResizedPair(ResizedImage resized0,
                                                                   ResizedImage resized1) override {
    StageTimer timer("backbone");
    auto f0 = Padded(std::move(resized0)), f1 = Padded(std::move(resized1));
    torch::InferenceMode guard;
    const int channels = network_->config().in_channels;
    auto both = f0->padded.image.size() == f1->padded.image.size()
                    ? network_->features_stacked(
                          ImagesToTensor({f0->padded.image, f1->padded.image}, channels, device_))
                    : network_->features_pair(Tensor(*f0), Tensor(*f1));
    f0->features = std::move(both[0]);
    f1->features = std::move(both[1]);
    return {f0, f1};
  }

  void PrepareForReuse(ImageFeatures& features) override {
    StageTimer timer("backbone");
    torch::InferenceMode guard;
    network_->AddDecoderTerms(dynamic_cast<NetworkFeatures&>(features).features);
  }

  Matches MatchExtracted(const ImageFeatures& features0, const ImageFeatures& features1) override {
    const auto& f0 = dynamic_cast<const NetworkFeatures&>(features0);
    const auto& f1 = dynamic_cast<const NetworkFeatures&>(features1);
    torch::InferenceMode guard;
    CountEvent("network passes");
    return FinalMatches(network_->forward_features(f0.features, f1.features, ValidSize(f0.padded),
                                                   ValidSize(f1.padded)),
                        0, f0.resized.image, f1.resized.image, Alignment());
  }

 private:
  static std::shared_ptr<NetworkFeatures> Padded(ResizedImage resized) {
    auto f = std::make_shared<NetworkFeatures>();
    f->padded = PadForNetwork(resized.image);
    f->resized = std::move(resized);
    return f;
  }

  torch::Tensor Tensor(const NetworkFeatures& f) const {
    return ImageToTensor(f.padded.image, network_->config().in_channels, device_);
  }

  const PatchAlignmentOptions* Alignment() const {
    return options().align_patches ? &options().alignment : nullptr;
  }

  static torch::Device ParseDevice(const std::string& name) {
    try {
      torch::Device d(name);
      ETO_REQUIRE(!d.is_cuda() || torch::cuda::is_available(),
                  "device '{}' was requested but this build or machine has no CUDA", name);
      return d;
    } catch (const c10::Error&) {
      throw InvalidInput(fmt::format("unknown device '{}'; use cpu or cuda[:N]", name));
    }
  }

  torch::Device device_;
  EtoNetwork network_{nullptr};
  bool bf16_ = false;
};

}  // namespace

Matches MatchWithNetwork(EtoNetwork& network, const cv::Mat& image0, const cv::Mat& image1,
                         const torch::Device& device, bool bf16,
                         const PatchAlignmentOptions* alignment, StageTimes* times) {
  StageTimer inputs("backbone");  // padding and tensors; forward() times the rest
  const ResizedImage p0 = PadForNetwork(image0), p1 = PadForNetwork(image1);
  const int channels = network->config().in_channels;
  torch::InferenceMode guard;
  CountEvent("network passes");
  const torch::Tensor t0 = ImageToTensor(p0.image, channels, device);
  const torch::Tensor t1 = ImageToTensor(p1.image, channels, device);
  inputs.Stop();
  if (network->Bf16() != bf16) network->SetBf16(bf16);  // no write when it holds: shared reads
  const NetworkOutput out = network->forward(t0, t1, ValidSize(p0), ValidSize(p1), times);
  return FinalMatches(out, 0, image0, image1, alignment);
}

std::vector<cv::Matx22f> KeptJacobians(const NetworkOutput& out, int64_t b) {
  const auto keep = out.keep[b].to(torch::kCPU);
  const int64_t n = keep.sum().item<int64_t>();
  std::vector<cv::Matx22f> jacobians(n, cv::Matx22f::eye());
  if (!out.segmented.H.defined() || n == 0) return jacobians;
  const auto H = out.segmented.H[b].to(torch::kCPU, torch::kDouble).index({keep}).contiguous();
  const auto P = out.P_s[b].to(torch::kCPU, torch::kDouble).index({keep}).contiguous();
  const auto h = H.accessor<double, 3>();
  const auto p = P.accessor<double, 2>();
  for (int64_t i = 0; i < n; ++i) {
    const double x = p[i][0], y = p[i][1];
    const double w = h[i][2][0] * x + h[i][2][1] * y + h[i][2][2];
    if (!(std::abs(w) > 1e-9)) continue;
    const double u = (h[i][0][0] * x + h[i][0][1] * y + h[i][0][2]) / w;
    const double v = (h[i][1][0] * x + h[i][1][1] * y + h[i][1][2]) / w;
    const cv::Matx22f J(static_cast<float>((h[i][0][0] - u * h[i][2][0]) / w),
                        static_cast<float>((h[i][0][1] - u * h[i][2][1]) / w),
                        static_cast<float>((h[i][1][0] - v * h[i][2][0]) / w),
                        static_cast<float>((h[i][1][1] - v * h[i][2][1]) / w));
    // A degenerate or wild hypothesis (folding, beyond 8x zoom) aligns nothing: identity.
    const double det = cv::determinant(J);
    if (std::isfinite(det) && det > 1.0 / 64 && det < 64) jacobians[i] = J;
  }
  return jacobians;
}

Matches FinalMatches(const NetworkOutput& out, int64_t b, const cv::Mat& image0,
                     const cv::Mat& image1, const PatchAlignmentOptions* alignment) {
  StageTimer readout("readout");
  Matches m = KeptMatches(out, b);
  readout.Stop();
  StageTimer align("patch alignment");
  if (alignment) AlignPatches(image0, image1, KeptJacobians(out, b), m, *alignment);
  return m;
}

Matches KeptMatches(const NetworkOutput& out, int64_t b) {
  const auto keep = out.keep[b].to(torch::kCPU);
  const auto P_s = out.P_s[b].to(torch::kCPU, torch::kFloat).index({keep}).contiguous();
  const auto P_t = out.P_t[b].to(torch::kCPU, torch::kFloat).index({keep}).contiguous();
  const auto conf = (out.coarse_conf[b] * out.fine_conf[b])
                        .to(torch::kCPU, torch::kFloat)
                        .index({keep})
                        .contiguous();
  Matches m;
  const int64_t n = P_s.size(0);
  m.Reserve(n);
  const float* s = P_s.data_ptr<float>();
  const float* t = P_t.data_ptr<float>();
  const float* c = conf.data_ptr<float>();
  for (int64_t i = 0; i < n; ++i) m.Add({s[2 * i], s[2 * i + 1]}, {t[2 * i], t[2 * i + 1]}, c[i]);
  return m;
}

std::unique_ptr<Matcher> CreateEtoMatcher(const MatcherOptions& options) {
  return std::make_unique<EtoMatcher>(options);
}

}  // namespace eto::model
