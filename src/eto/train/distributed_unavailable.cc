// DataParallel for a libtorch without c10d's Gloo headers (some torch-only builds): a
// multi-process run is refused with a clear message; single-process training is unaffected.
#include "eto/train/distributed.h"

#include "eto/util/check.h"

namespace eto::train {

struct DataParallel::Impl {};

void DistributedOptions::Check() const {
  ETO_REQUIRE(world_size == 1,
              "multi-process training needs a libtorch with c10d (Gloo); this build has none: "
              "run with world size 1");
}

DataParallel::DataParallel(const DistributedOptions& options) { options.Check(); }
DataParallel::~DataParallel() = default;
int DataParallel::rank() const { return 0; }
int DataParallel::world_size() const { return 1; }
void DataParallel::Broadcast(const std::vector<torch::Tensor>&) {}
void DataParallel::AverageGradients(const std::vector<torch::Tensor>&) {}
double DataParallel::Average(double value) { return value; }

}  // namespace eto::train
