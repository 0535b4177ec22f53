// Multi-process data-parallel training on torch's c10d (ProcessGroupGloo over TCP).
//
// Every process holds a full replica; rank 0's initial weights are broadcast; after each
// backward pass the gradients are averaged across processes (one coalesced all-reduce), so
// the replicas stay identical. Launch one process per worker with the same world size and
// master address/port and distinct ranks (a Slurm array or Kubernetes indexed job supplies
// the rank).
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

namespace eto::train {

struct DistributedOptions {
  int world_size = 1;
  int rank = 0;
  std::string master_addr = "127.0.0.1";
  int master_port = 29500;
  int timeout_s = 300;
  bool enabled() const { return world_size > 1; }
  void Check() const;
};

class DataParallel {
 public:
  // Connects to the other processes (rank 0 hosts the rendezvous store); blocks until all
  // world_size processes have joined or the timeout passes (then throws InvalidInput).
  explicit DataParallel(const DistributedOptions& options);
  ~DataParallel();
  int rank() const;
  int world_size() const;
  // Copies rank 0's tensors into every replica.
  void Broadcast(const std::vector<torch::Tensor>& tensors);
  // Replaces each parameter's gradient by its mean over the processes.
  void AverageGradients(const std::vector<torch::Tensor>& parameters);
  // Mean of a scalar over the processes.
  double Average(double value);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace eto::train
