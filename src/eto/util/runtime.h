// Process-wide runtime set-up for fast CPU inference and training.
#pragma once

#include <cstdint>
#include <functional>

namespace eto {

// Call once at program start (the CLI and the tests do):
//  * keeps glibc from returning freed memory to the OS after every large tensor, which
//    costs several times the compute in eager torch, and gives every thread the main arena
//    (docs/ARCHITECTURE.md, threads and memory);
//  * sets torch's intra-op thread count to `threads`, or to the number of cores when
//    threads <= 0 (torch defaults to 1 here);
//  * takes the first reading of the machine's load (AdaptThreadsToLoad).
void InitRuntime(int threads = 0);

// The cores this process may run on (its CPU affinity), at least 1.
int AvailableCores();

// torch's current intra-op thread count.
int NumThreads();

// Sets the thread count of every pool eto's work runs on (<= 0: the number of cores):
// torch's intra-op OpenMP threads (and so OpenBLAS's, built on OpenMP) and, in the OpenCV
// build, OpenCV's. Two matchers on two threads with 1 each then use one core each. With
// load adaptation on, this is the most eto uses (see AdaptThreadsToLoad).
void SetNumThreads(int threads);

// Threads beside other load: the cores this process may use, less those other processes kept
// busy (rounded), at least 1 and at most `requested`.
int ThreadsBesideLoad(int requested, int cores, double others_busy_cores);

// Cores other processes kept busy over the interval since the previous reading (/proc/stat
// over this process's CPUs, less this process's own time); negative on the first call, where
// /proc cannot be read, and less than 0.2 s after the previous reading (which then stays the
// start of the interval). InitRuntime takes the first reading.
double OthersBusyCores();

// Re-decides the thread count from the load of the last half second or more (cheap: two
// /proc reads; between decisions nothing is read): SetNumThreads' count, less the cores other
// processes keep busy. OpenMP threads that wait for a core another process holds stall every
// parallel region: beside a busy 2-thread process, 2 fixed threads on 2 cores ran 8-12x slower
// than 1 (docs/PIPELINE.md, threads). The matchers call it before each pair. No-op when off.
void AdaptThreadsToLoad();
// Turns the adaptation on (the default) or off (SetNumThreads' count always).
void SetThreadAdaptation(bool on);

// The cores eto may use now: SetNumThreads' count, less those other processes keep busy when
// the adaptation is on (re-decided as AdaptThreadsToLoad does), without changing any pool.
// For work that spreads over threads of its own (batch matching's workers).
int CoresBesideLoad();

// Gives the calling thread `threads` OpenMP threads of its own for torch's work, and leaves
// its count alone from then on (AdaptThreadsToLoad and SetNumThreads called on it change
// nothing): for worker threads that each run a share of the cores. The other threads' counts
// and the process's default stay.
void PinThreadsOfThisThread(int threads);

// Runs fn(begin, end) over [0, n) in chunks of `chunk` that torch's threads take in turn, so
// that uneven work (matches whose iterations stop early) spreads over the threads. For CPU work
// right after the network: on torch's own pool, no second pool's threads share the cores with
// torch's threads still spinning after their last operation. The first exception is rethrown.
void ParallelChunks(int64_t n, int64_t chunk, const std::function<void(int64_t, int64_t)>& fn);

}  // namespace eto
