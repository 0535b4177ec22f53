#include "eto/model/dnnl_conv.h"

#include <ATen/Parallel.h>

#include <cstring>
#include <map>
#include <mutex>
#include <tuple>

#include "eto/util/check.h"

#ifdef ETO_WITH_DNNL
#include <dnnl.hpp>
#endif

namespace eto::model {

#ifdef ETO_WITH_DNNL

bool DnnlConvAvailable() { return true; }

namespace {

using dnnl::memory;
using Tag = memory::format_tag;

// Plans kept per layer (each holds the layer's weights in the primitive's layout): the
// shapes of one matcher's passes, not every size a long run meets.
constexpr size_t kPlansPerLayer = 8;

dnnl::engine& CpuEngine() {
  static dnnl::engine engine(dnnl::engine::kind::cpu, 0);
  return engine;
}

}  // namespace

// A compiled convolution for one input shape: the primitive (reading and writing the
// caller's channels-last tensors in place) and the weights in its own layout.
struct Plan {
  dnnl::convolution_forward conv;
  memory::desc src, dst, scratch;
  memory weights, bias;
  std::vector<int64_t> out_sizes;
};

struct DnnlConv::Impl {
  torch::Tensor weight, bias;  // OIHW, [O]: the user's copies
  mutable std::mutex mutex;
  // Input shape, stride, padding, ReLU, residual, and the thread count: oneDNN splits a
  // primitive's work for the threads there are when it is created, so a primitive made for two
  // would keep running on two after the matcher drops to one beside a busy process.
  using Key = std::tuple<int64_t, int64_t, int64_t, int64_t, int64_t, int64_t, bool, bool, int>;
  // Plans by shape, with the call count that orders their eviction.
  struct Entry {
    std::shared_ptr<const Plan> plan;
    uint64_t used = 0;
  };
  mutable std::map<Key, Entry> plans;
  mutable uint64_t calls = 0;

  std::shared_ptr<const Plan> Get(const torch::Tensor& x, int64_t stride, int64_t padding,
                                  bool relu, bool residual) const;
};

std::shared_ptr<const Plan> DnnlConv::Impl::Get(const torch::Tensor& x, int64_t stride,
                                                int64_t padding, bool relu, bool residual) const {
  const Key key{x.size(0), x.size(1), x.size(2),
                x.size(3), stride,    padding,
                relu,      residual,  at::get_num_threads()};
  std::lock_guard<std::mutex> lock(mutex);
  ++calls;
  if (auto it = plans.find(key); it != plans.end()) {
    it->second.used = calls;
    return it->second.plan;
  }
  if (plans.size() >= kPlansPerLayer) {
    auto oldest = plans.begin();
    for (auto it = plans.begin(); it != plans.end(); ++it)
      if (it->second.used < oldest->second.used) oldest = it;
    plans.erase(oldest);
  }

  const int64_t O = weight.size(0), k = weight.size(2);
  const memory::dims src_dims{x.size(0), x.size(1), x.size(2), x.size(3)};
  const memory::dims dst_dims{x.size(0), O, (x.size(2) + 2 * padding - k) / stride + 1,
                              (x.size(3) + 2 * padding - k) / stride + 1};
  const memory::dims w_dims{O, weight.size(1), k, weight.size(3)};
  const memory::dims strides{stride, stride}, pads{padding, padding};
  const auto f32 = memory::data_type::f32;
  const memory::desc user_src(src_dims, f32, Tag::nhwc), user_dst(dst_dims, f32, Tag::nhwc);
  const memory::desc bias_md({O}, f32, Tag::x), any_w(w_dims, f32, Tag::any);

  dnnl::post_ops ops;
  if (residual) ops.append_sum(1.0f);
  if (relu) ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_relu, 0.0f, 0.0f);
  dnnl::primitive_attr attr;
  attr.set_post_ops(ops);
  attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);

  const dnnl::convolution_forward::desc d(dnnl::prop_kind::forward_inference,
                                          dnnl::algorithm::convolution_direct, user_src, any_w,
                                          bias_md, user_dst, strides, pads, pads);
  const dnnl::convolution_forward::primitive_desc pd(d, attr, CpuEngine());

  auto plan = std::make_shared<Plan>();
  plan->conv = dnnl::convolution_forward(pd);
  plan->src = user_src;
  plan->dst = user_dst;
  plan->scratch = pd.scratchpad_desc();
  dnnl::stream stream(CpuEngine());
  memory user_w(memory::desc(w_dims, f32, Tag::oihw), CpuEngine(), weight.data_ptr());
  plan->weights = memory(pd.weights_desc(), CpuEngine());
  dnnl::reorder(user_w, plan->weights).execute(stream, user_w, plan->weights);
  plan->bias = memory(bias_md, CpuEngine());
  std::memcpy(plan->bias.get_data_handle(), bias.data_ptr(), O * sizeof(float));
  stream.wait();
  plan->out_sizes = {dst_dims.begin(), dst_dims.end()};
  plans[key] = Entry{plan, calls};
  return plan;
}

DnnlConv::DnnlConv(const torch::Tensor& weight, const torch::Tensor& bias)
    : impl_(std::make_unique<Impl>()) {
  ETO_CHECK(weight.dim() == 4 && weight.size(2) == weight.size(3) && bias.dim() == 1 &&
                bias.size(0) == weight.size(0),
            "DnnlConv: weight [O, C, k, k] and bias [O] expected");
  impl_->weight = weight.detach().to(torch::kCPU, torch::kFloat).contiguous().clone();
  impl_->bias = bias.detach().to(torch::kCPU, torch::kFloat).contiguous().clone();
}

DnnlConv::~DnnlConv() = default;

torch::Tensor DnnlConv::Run(const torch::Tensor& input, int64_t stride, int64_t padding, bool relu,
                            const torch::Tensor& residual) const {
  ETO_CHECK(input.dim() == 4 && input.size(1) == impl_->weight.size(1) &&
                input.scalar_type() == torch::kFloat && input.device().is_cpu(),
            "DnnlConv: fp32 CPU input [N, {}, H, W] expected", impl_->weight.size(1));
  const auto x = input.contiguous(torch::MemoryFormat::ChannelsLast);
  const auto plan = impl_->Get(x, stride, padding, relu, residual.defined());
  auto out =
      torch::empty(plan->out_sizes, x.options().memory_format(torch::MemoryFormat::ChannelsLast));
  if (residual.defined()) {
    ETO_CHECK(residual.sizes() == out.sizes(), "DnnlConv: residual of the output's shape expected");
    out.copy_(residual);
  }
  auto& engine = CpuEngine();
  dnnl::stream stream(engine);
  const auto scratch_buf = torch::empty({static_cast<int64_t>(plan->scratch.get_size())},
                                        x.options().dtype(torch::kByte));
  plan->conv.execute(
      stream, {{DNNL_ARG_SRC, memory(plan->src, engine, x.data_ptr())},
               {DNNL_ARG_WEIGHTS, plan->weights},
               {DNNL_ARG_BIAS, plan->bias},
               {DNNL_ARG_DST, memory(plan->dst, engine, out.data_ptr())},
               {DNNL_ARG_SCRATCHPAD, memory(plan->scratch, engine, scratch_buf.data_ptr())}});
  stream.wait();
  return out;
}

#else  // !ETO_WITH_DNNL

bool DnnlConvAvailable() { return false; }

struct DnnlConv::Impl {};

DnnlConv::DnnlConv(const torch::Tensor&, const torch::Tensor&) {
  throw Error("DnnlConv: this build has no oneDNN (DnnlConvAvailable() is false)");
}
DnnlConv::~DnnlConv() = default;
torch::Tensor DnnlConv::Run(const torch::Tensor&, int64_t, int64_t, bool,
                            const torch::Tensor&) const {
  throw Error("DnnlConv: this build has no oneDNN");
}

#endif

}  // namespace eto::model
