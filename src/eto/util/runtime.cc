#include "eto/util/runtime.h"

#include <ATen/Parallel.h>
#include <malloc.h>
#include <sched.h>

#include <atomic>
#include <thread>

#ifdef ETO_WITH_OPENCV
#include <opencv2/core/utility.hpp>
#endif

namespace eto {

void InitRuntime(int threads) {
  static bool malloc_tuned = false;
  if (!malloc_tuned) {
    mallopt(M_MMAP_THRESHOLD, 512 << 20);
    mallopt(M_TRIM_THRESHOLD, 512 << 20);
    // One arena for every thread: the per-thread arenas glibc gives other threads are heaps
    // it hands back to the system and faults in again, so a match on a second thread ran 27 %
    // slower than on the main one and two threads at once 2-3x one alone; with the main
    // arena, 1.1x (docs/ARCHITECTURE.md, threads and memory).
    mallopt(M_ARENA_MAX, 1);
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
  // torch's OpenMP threads (which OpenBLAS's OpenMP build shares): a count OpenMP keeps per
  // calling thread. Only when it changes: setting it also empties oneDNN's cache of compiled
  // kernels, which every later pass would then rebuild.
  if (at::get_num_threads() != threads) at::set_num_threads(threads);
#ifdef ETO_WITH_OPENCV
  // OpenCV's own pool (TBB in Debian's build: SIFT, warps, RANSAC) is one for the process, and
  // remaking it waits for the work in it: only when the count changes.
  static std::atomic<int> opencv_threads{-1};
  if (opencv_threads.exchange(threads) != threads) cv::setNumThreads(threads);
#endif
}

}  // namespace eto
