// Process-wide runtime set-up for fast CPU inference and training.
#pragma once

namespace eto {

// Call once at program start (the CLI and the tests do):
//  * keeps glibc from returning freed memory to the OS after every large tensor, which
//    costs several times the compute in eager torch, and gives every thread the main arena
//    (docs/ARCHITECTURE.md, threads and memory);
//  * sets torch's intra-op thread count to `threads`, or to the number of cores when
//    threads <= 0 (torch defaults to 1 here).
void InitRuntime(int threads = 0);

// The cores this process may run on (its CPU affinity), at least 1.
int AvailableCores();

// torch's current intra-op thread count.
int NumThreads();

// Sets the thread count of every pool eto's work runs on (<= 0: the number of cores):
// torch's intra-op OpenMP threads (and so OpenBLAS's, built on OpenMP) and, in the OpenCV
// build, OpenCV's. Two matchers on two threads with 1 each then use one core each.
void SetNumThreads(int threads);

}  // namespace eto
