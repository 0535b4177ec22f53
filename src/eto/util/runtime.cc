#include "eto/util/runtime.h"

#include <ATen/Parallel.h>
#include <malloc.h>

#include <thread>

namespace eto {

void InitRuntime(int threads) {
  static bool malloc_tuned = false;
  if (!malloc_tuned) {
    mallopt(M_MMAP_THRESHOLD, 512 << 20);
    mallopt(M_TRIM_THRESHOLD, 512 << 20);
    malloc_tuned = true;
  }
  SetNumThreads(threads);
}

int NumThreads() { return at::get_num_threads(); }

void SetNumThreads(int threads) {
  if (threads <= 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  at::set_num_threads(threads);
}

}  // namespace eto
