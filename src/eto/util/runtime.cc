#include "eto/util/runtime.h"

#include <ATen/Parallel.h>
#include <malloc.h>
#include <omp.h>
#include <sched.h>

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <atomic>
#include <cmath>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>

#include "eto/util/timer.h"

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
  // The load's first reading, so that the first pair's AdaptThreadsToLoad can already decide
  // (else the first second runs at the full count beside a busy process, and then compiles
  // every kernel again at the new one).
  OthersBusyCores();
}

int NumThreads() { return at::get_num_threads(); }

int AvailableCores() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) == 0) return std::max(1, CPU_COUNT(&set));
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

namespace {

std::atomic<int> requested_threads{0};  // SetNumThreads' count
std::atomic<int> load_cap{1 << 20};     // AdaptThreadsToLoad's last decision
std::atomic<bool> adapt_to_load{true};
thread_local bool pinned_thread = false;  // PinThreadsOfThisThread

void ApplyThreads(int threads) {
  if (pinned_thread) return;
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

// Busy ticks of the CPUs in this process's affinity set (/proc/stat: user, nice, system, irq,
// softirq, steal), or -1.
double BusyTicks() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) != 0) return -1;
  std::ifstream stat("/proc/stat");
  if (!stat) return -1;
  double busy = 0;
  bool any = false;
  for (std::string line; std::getline(stat, line);) {
    if (line.rfind("cpu", 0) != 0 || line.size() < 4 || !std::isdigit(line[3])) continue;
    std::istringstream in(line.substr(3));
    int cpu = -1;
    double user = 0, nice = 0, system = 0, idle = 0, iowait = 0, irq = 0, softirq = 0, steal = 0;
    in >> cpu >> user >> nice >> system >> idle >> iowait >> irq >> softirq >> steal;
    if (!in || cpu < 0 || cpu >= CPU_SETSIZE || !CPU_ISSET(cpu, &set)) continue;
    busy += user + nice + system + irq + softirq + steal;
    any = true;
  }
  return any ? busy : -1;
}

// This process's own ticks (/proc/self/stat: utime + stime, all its threads), or -1.
double SelfTicks() {
  std::ifstream stat("/proc/self/stat");
  std::string text((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
  const size_t close = text.rfind(')');  // the command name may hold spaces
  if (close == std::string::npos) return -1;
  std::istringstream in(text.substr(close + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && in >> field; ++i) {  // fields 3.. after "pid (comm)"
    if (i == 14) utime = std::atof(field.c_str());
    if (i == 15) stime = std::atof(field.c_str());
  }
  return in ? utime + stime : -1;
}

// The shortest interval a load reading spans, in seconds.
constexpr double kMinLoadInterval = 0.2;

double NowSeconds() {
  static const Timer since_start;
  return since_start.ElapsedMs() / 1000.0;
}

int RequestedThreads() {
  return requested_threads > 0 ? requested_threads.load() : AvailableCores();
}

}  // namespace

void SetNumThreads(int threads) {
  if (threads <= 0) threads = AvailableCores();
  requested_threads = threads;
  ApplyThreads(adapt_to_load ? std::min(threads, load_cap.load()) : threads);
}

int ThreadsBesideLoad(int requested, int cores, double others_busy_cores) {
  requested = std::max(1, requested);
  if (others_busy_cores < 0) return std::min(requested, std::max(1, cores));
  const int free = cores - static_cast<int>(std::lround(others_busy_cores));
  return std::clamp(free, 1, requested);
}

double OthersBusyCores() {
  static std::mutex mutex;
  static double last_wall = -1, last_busy = -1, last_self = -1;
  const std::lock_guard<std::mutex> lock(mutex);
  const double wall = NowSeconds();
  // /proc counts in ticks (10 ms): a shorter interval reads noise. Keep the baseline.
  if (last_wall >= 0 && wall - last_wall < kMinLoadInterval) return -1;
  const double busy = BusyTicks(), self = SelfTicks();
  const double tick = static_cast<double>(sysconf(_SC_CLK_TCK));
  double others = -1;
  if (last_wall >= 0 && busy >= 0 && self >= 0 && last_busy >= 0 && last_self >= 0 &&
      wall > last_wall && tick > 0)
    others = std::max(0.0, ((busy - last_busy) - (self - last_self)) / tick / (wall - last_wall));
  last_wall = wall;
  last_busy = busy;
  last_self = self;
  return others;
}

namespace {

// Re-decides load_cap from the load of the last half second or more; false when no new
// decision was made.
bool DecideLoadCap() {
  static std::mutex mutex;
  static double last_decision = -1;
  double others = -1;
  {
    const std::lock_guard<std::mutex> lock(mutex);
    const double now = NowSeconds();
    if (last_decision >= 0 && now - last_decision < 0.5) return false;
    others = OthersBusyCores();
    if (others < 0) return false;  // no reading yet, or too short an interval
    last_decision = now;
  }
  load_cap = ThreadsBesideLoad(RequestedThreads(), AvailableCores(), others);
  return true;
}

}  // namespace

void AdaptThreadsToLoad() {
  if (!adapt_to_load || pinned_thread) return;
  if (DecideLoadCap()) ApplyThreads(load_cap);
}

int CoresBesideLoad() {
  if (!adapt_to_load) return RequestedThreads();
  DecideLoadCap();
  return std::min(RequestedThreads(), load_cap.load());
}

void PinThreadsOfThisThread(int threads) {
  at::get_num_threads();  // torch's first call on a thread sets the process's count there
  omp_set_num_threads(std::max(1, threads));
  pinned_thread = true;
}

void SetThreadAdaptation(bool on) {
  adapt_to_load = on;
  if (!on) load_cap = 1 << 20;
  ApplyThreads(RequestedThreads());
}

void ParallelChunks(int64_t n, int64_t chunk, const std::function<void(int64_t, int64_t)>& fn) {
  if (n <= 0) return;
  chunk = std::max<int64_t>(chunk, 1);
  const int64_t chunks = (n + chunk - 1) / chunk;
  std::atomic<int64_t> next{0};
  // One task per thread; each takes the next chunk until none is left.
  at::parallel_for(0, std::min<int64_t>(at::get_num_threads(), chunks), 1, [&](int64_t, int64_t) {
    for (int64_t c; (c = next.fetch_add(1)) < chunks;) fn(c * chunk, std::min(n, (c + 1) * chunk));
  });
}

}  // namespace eto
