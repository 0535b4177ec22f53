#include "eto/util/runtime.h"

#include <ATen/Parallel.h>
#include <malloc.h>
#include <sched.h>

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

int AvailableCores() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) == 0) return std::max(1, CPU_COUNT(&set));
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

void SetNumThreads(int threads) {
  if (threads <= 0) threads = AvailableCores();
  at::set_num_threads(threads);
}

}  // namespace eto
