#include "eto/train/distributed.h"

#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include "eto/util/check.h"

namespace eto::train {

void DistributedOptions::Check() const {
  ETO_REQUIRE(world_size >= 1 && rank >= 0 && rank < world_size,
              "distributed: need world_size >= 1 and 0 <= rank < world_size (got {} and {})",
              world_size, rank);
  ETO_REQUIRE(master_port > 0 && master_port < 65536, "distributed: bad master port {}",
              master_port);
  ETO_REQUIRE(timeout_s >= 1, "distributed: timeout must be >= 1 s");
}

struct DataParallel::Impl {
  c10::intrusive_ptr<c10d::TCPStore> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
  int rank = 0, world = 1;
};

DataParallel::DataParallel(const DistributedOptions& o) : impl_(std::make_unique<Impl>()) {
  o.Check();
  impl_->rank = o.rank;
  impl_->world = o.world_size;
  try {
    c10d::TCPStoreOptions so;
    so.port = static_cast<uint16_t>(o.master_port);
    so.isServer = o.rank == 0;
    so.numWorkers = o.world_size;
    so.waitWorkers = true;
    so.timeout = std::chrono::seconds(o.timeout_s);
    impl_->store = c10::make_intrusive<c10d::TCPStore>(o.master_addr, so);
    auto go = c10d::ProcessGroupGloo::Options::create(std::chrono::seconds(o.timeout_s));
    go->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname(o.master_addr));
    impl_->group =
        c10::make_intrusive<c10d::ProcessGroupGloo>(impl_->store, o.rank, o.world_size, go);
  } catch (const std::exception& e) {
    throw InvalidInput(fmt::format("distributed: rank {} of {} could not join {}:{}: {}", o.rank,
                                   o.world_size, o.master_addr, o.master_port,
                                   std::string(e.what()).substr(0, 300)));
  }
}

DataParallel::~DataParallel() = default;
int DataParallel::rank() const { return impl_->rank; }
int DataParallel::world_size() const { return impl_->world; }

void DataParallel::Broadcast(const std::vector<torch::Tensor>& tensors) {
  torch::NoGradGuard no_grad;
  for (const auto& t : tensors) {
    std::vector<at::Tensor> one{t.detach()};
    impl_->group->broadcast(one)->wait();
  }
}

void DataParallel::AverageGradients(const std::vector<torch::Tensor>& parameters) {
  std::vector<torch::Tensor> grads;
  for (const auto& p : parameters) {
    if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
    grads.push_back(p.grad().flatten());
  }
  std::vector<at::Tensor> flat{torch::cat(grads)};
  impl_->group->allreduce(flat)->wait();
  flat[0].div_(impl_->world);
  int64_t offset = 0;
  for (const auto& p : parameters) {
    const int64_t n = p.numel();
    p.mutable_grad().copy_(flat[0].narrow(0, offset, n).view_as(p));
    offset += n;
  }
}

double DataParallel::Average(double value) {
  std::vector<at::Tensor> t{torch::tensor({value}, torch::kDouble)};
  impl_->group->allreduce(t)->wait();
  return t[0].item<double>() / impl_->world;
}

}  // namespace eto::train
