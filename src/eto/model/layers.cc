#include "eto/model/layers.h"

#include <ATen/autocast_mode.h>

#include "eto/util/check.h"

namespace eto::model {

namespace {
thread_local FlopCount* g_flops = nullptr;
}  // namespace

FlopCount::FlopCount() : previous_(g_flops) { g_flops = this; }
FlopCount::~FlopCount() { g_flops = previous_; }
void FlopCount::Add(double flops) {
  if (g_flops) g_flops->total_ += flops;
}

ConvBnImpl::ConvBnImpl(int in, int out, int kernel, int stride, bool relu)
    : relu_(relu), stride_(stride), padding_(kernel / 2) {
  conv_ = register_module("conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, kernel)
                                                        .stride(stride)
                                                        .padding(kernel / 2)
                                                        .bias(false)));
  bn_ = register_module("bn", torch::nn::BatchNorm2d(out));
}

torch::Tensor ConvBnImpl::forward(const torch::Tensor& x) { return Apply(x, stride_, padding_); }

torch::Tensor ConvBnImpl::Counted(const torch::Tensor& y) const {
  if (g_flops) {
    const auto& w = conv_->weight;
    FlopCount::Add(2.0 * y.numel() * w.size(1) * w.size(2) * w.size(3));
  }
  return y;
}

bool ConvBnImpl::OnDnnl(std::initializer_list<torch::Tensor> inputs) const {
  return dnnl_ && fused_ && inputs.begin()->numel() > 0 && FusedCpuPathApplies(inputs);
}

torch::Tensor ConvBnImpl::Apply(const torch::Tensor& x, int64_t stride, int64_t padding) {
  if (OnDnnl({x})) return Counted(dnnl_->Run(x, stride, padding, relu_));
  const auto y = Counted(fused_ ? torch::conv2d(x, fused_weight_, fused_bias_, stride, padding)
                                : bn_(torch::conv2d(x, conv_->weight, {}, stride, padding)));
  return relu_ ? torch::relu(y) : y;
}

torch::Tensor ConvBnImpl::AddRelu(const torch::Tensor& x, const torch::Tensor& residual) {
  ETO_CHECK(!relu_, "AddRelu: the layer has a ReLU of its own");
  if (OnDnnl({x, residual}))
    return Counted(dnnl_->Run(x, stride_, padding_, /*relu=*/true, residual));
  return torch::relu(Apply(x, stride_, padding_) + residual);
}

void ConvBnImpl::Fuse() {
  torch::NoGradGuard no_grad;
  const auto scale = bn_->weight / torch::sqrt(bn_->running_var + bn_->options.eps());
  fused_weight_ = (conv_->weight * scale.view({-1, 1, 1, 1})).contiguous();
  fused_bias_ = (bn_->bias - bn_->running_mean * scale).contiguous();
  fused_ = true;
  dnnl_.reset();
  if (DnnlServes(fused_weight_)) dnnl_ = std::make_shared<DnnlConv>(fused_weight_, fused_bias_);
}

void FuseForInference(torch::nn::Module& module) {
  const auto modules = module.modules(/*include_self=*/true);
  for (auto& m : modules)
    if (auto* c = m->as<ConvBnImpl>()) c->Fuse();
  for (auto& m : modules)
    if (auto* f = dynamic_cast<Fusable*>(m.get()); f && !m->as<ConvBnImpl>()) f->Fuse();
}

void UnfuseForInference(torch::nn::Module& module) {
  for (auto& m : module.modules(/*include_self=*/true))
    if (auto* f = dynamic_cast<Fusable*>(m.get())) f->Unfuse();
}

namespace {

// rows [N, k] times w [m, k] (transposed), plus bias: [N, m], as a 1x1 convolution of a
// [1, k, 1, N] map whose memory is the rows themselves (channels-last); its output
// [1, m, 1, N] comes back channels-last, i.e. as rows of m.
torch::Tensor RowConvolution(const torch::Tensor& rows, const torch::Tensor& w,
                             const torch::Tensor& bias) {
  const int64_t N = rows.size(0), k = rows.size(1);
  const auto map = rows.reshape({1, 1, N, k}).permute({0, 3, 1, 2});
  const auto y = torch::conv2d(map, w.reshape({w.size(0), k, 1, 1}), bias);
  return y.permute({0, 2, 3, 1}).reshape({N, w.size(0)});
}

}  // namespace

torch::Tensor Linear(const torch::Tensor& x, const torch::Tensor& weight,
                     const torch::Tensor& bias) {
  const int64_t k = x.size(-1), m = weight.size(0);
  const int64_t rows = k > 0 ? x.numel() / k : 0;
  if (rows < 16 || !FusedCpuPathApplies({x, weight})) return torch::linear(x, weight, bias);
  auto sizes = x.sizes().vec();
  sizes.back() = m;
  return RowConvolution(x.reshape({rows, k}), weight, bias).reshape(sizes);
}

torch::Tensor CountedLinear(torch::nn::Linear& layer, const torch::Tensor& x) {
  if (g_flops) FlopCount::Add(2.0 * (x.numel() / x.size(-1)) * layer->weight.numel());
  return Linear(x, layer->weight, layer->bias);
}

torch::Tensor FusedLinear::operator()(const torch::Tensor& x, bool relu) {
  const int64_t k = x.size(-1), m = layer_->weight.size(0);
  const int64_t rows = k > 0 ? x.numel() / k : 0;
  if (!dnnl_ || rows < 16 || !FusedCpuPathApplies({x})) {
    const auto y = CountedLinear(layer_, x);
    return relu ? torch::relu(y) : y;
  }
  FlopCount::Add(2.0 * rows * layer_->weight.numel());
  // The rows [rows, k] as a [1, k, 1, rows] map whose memory they are (channels-last).
  const auto map = x.reshape({1, 1, rows, k}).permute({0, 3, 1, 2});
  auto sizes = x.sizes().vec();
  sizes.back() = m;
  return dnnl_->Run(map, 1, 0, relu).permute({0, 2, 3, 1}).reshape(sizes);
}

void FusedLinear::Fuse() {
  dnnl_.reset();
  const auto& w = layer_->weight;
  if (!DnnlServes(w)) return;
  const auto bias = layer_->bias.defined() ? layer_->bias : torch::zeros({w.size(0)}, w.options());
  dnnl_ = std::make_shared<DnnlConv>(w.view({w.size(0), w.size(1), 1, 1}), bias);
}

MlpImpl::MlpImpl(const std::vector<int>& sizes) {
  ETO_CHECK(sizes.size() >= 2, "an MLP needs at least an input and an output size");
  for (size_t i = 0; i + 1 < sizes.size(); ++i)
    layers_.emplace_back(
        register_module("fc" + std::to_string(i), torch::nn::Linear(sizes[i], sizes[i + 1])));
}

torch::Tensor MlpImpl::forward(torch::Tensor x) {
  for (size_t i = 0; i < layers_.size(); ++i) x = layers_[i](x, /*relu=*/i + 1 < layers_.size());
  return x;
}

void MlpImpl::Fuse() {
  for (auto& l : layers_) l.Fuse();
}

void MlpImpl::Unfuse() {
  for (auto& l : layers_) l.Unfuse();
}

PositionEncodingImpl::PositionEncodingImpl(int dim) {
  mlp_ = register_module("mlp", Mlp(std::vector<int>{2, dim, dim}));
}

torch::Tensor PositionEncodingImpl::forward(int64_t h, int64_t w,
                                            const torch::TensorOptions& options) {
  const auto ys = torch::arange(h, options).div(std::max<int64_t>(h - 1, 1));
  const auto xs = torch::arange(w, options).div(std::max<int64_t>(w - 1, 1));
  const auto grid = torch::stack(torch::meshgrid({ys, xs}, "ij"), -1).flip(-1);  // (x, y)
  return mlp_(grid.reshape({h * w, 2}));
}

torch::Tensor SplitHeads(const torch::Tensor& x, int heads) {
  return x.unflatten(-1, {heads, x.size(-1) / heads}).transpose(1, 2);
}

torch::Tensor MergeHeads(const torch::Tensor& x) { return x.transpose(1, 2).flatten(-2); }

torch::Tensor SoftmaxAttention(const torch::Tensor& q, const torch::Tensor& k,
                               const torch::Tensor& v, const torch::Tensor& key_valid) {
  FlopCount::Add(4.0 * q.numel() * k.size(-2));
  const double root_d = std::sqrt(static_cast<double>(q.size(-1)));
  const auto masked = [&](const torch::Tensor& logits) {
    if (!key_valid.defined()) return logits;
    return logits.masked_fill(~key_valid.view({key_valid.size(0), 1, 1, -1}),
                              -std::numeric_limits<float>::infinity());
  };
  if (q.numel() > 0 && k.numel() > 0 && FusedCpuPathApplies({q, k, v})) {
    // Both products through oneDNN on the operands as they lie (the heads' views of the
    // token rows, K transposed), the second written straight into the layout in which
    // MergeHeads reads it as rows: [B, Nq, H, D] viewed as [B, H, Nq, D].
    const int64_t B = q.size(0), H = q.size(1), Nq = q.size(2), Nk = k.size(2), D = v.size(3);
    const auto logits = torch::empty({B, H, Nq, Nk}, q.options());
    const auto out = torch::empty({B, Nq, H, D}, q.options()).permute({0, 2, 1, 3});
    if (DnnlMatmul(q, k.transpose(-1, -2), logits, static_cast<float>(1.0 / root_d)) &&
        DnnlMatmul(torch::softmax(masked(logits), -1), v, out))
      return out;
  }
  const auto logits = masked(torch::matmul(q, k.transpose(-1, -2)) / root_d);
  return torch::matmul(torch::softmax(logits, -1), v);
}

torch::Tensor LinearAttention(const torch::Tensor& q, const torch::Tensor& k,
                              const torch::Tensor& v, const torch::Tensor& key_valid) {
  const auto Q = torch::elu(q) + 1, K0 = torch::elu(k) + 1;
  auto K = K0;
  auto V = v;
  if (key_valid.defined()) {
    const auto m = key_valid.view({key_valid.size(0), 1, -1, 1}).to(q.scalar_type());
    K = K * m;
    V = V * m;
  }
  const auto KV = torch::matmul(K.transpose(-1, -2), V);                    // [B,H,D,D]
  const auto Z = 1.0 / (torch::matmul(Q, K.sum(-2).unsqueeze(-1)) + 1e-6);  // [B,H,Nq,1]
  FlopCount::Add(2.0 * k.numel() * v.size(-1) + 2.0 * q.numel() * v.size(-1));
  return torch::matmul(Q, KV) * Z;
}

bool FusedCpuPathApplies(std::initializer_list<torch::Tensor> inputs) {
  // Under CPU autocast torch's own operators run in bf16 (the backbone with --dtype bf16); an
  // fp32 kernel would silently run it in fp32.
  if (torch::GradMode::is_enabled() || at::autocast::is_cpu_enabled()) return false;
  for (const auto& t : inputs)
    if (!t.device().is_cpu() || t.scalar_type() != torch::kFloat) return false;
  return true;
}

torch::Tensor SampleAtPixels(const torch::Tensor& f, const torch::Tensor& xy, int stride) {
  // Level cell i covers pixels [stride*i, stride*(i+1)-1]; with align_corners = false,
  // grid_sample's -1 and +1 are the outer edges of the level, i.e. pixel -0.5 and
  // stride*w - 0.5.
  const int64_t h = f.size(2), w = f.size(3);
  const auto sx = (xy.select(-1, 0) + 0.5) / (stride * w) * 2.0 - 1.0;
  const auto sy = (xy.select(-1, 1) + 0.5) / (stride * h) * 2.0 - 1.0;
  const auto grid = torch::stack({sx, sy}, -1).unsqueeze(1).to(f.scalar_type());  // [B,1,N,2]
  const auto out = torch::nn::functional::grid_sample(f, grid,
                                                      torch::nn::functional::GridSampleFuncOptions()
                                                          .mode(torch::kBilinear)
                                                          .padding_mode(torch::kZeros)
                                                          .align_corners(false));  // [B,C,1,N]
  return out.squeeze(2).transpose(1, 2);
}

}  // namespace eto::model
