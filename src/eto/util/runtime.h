// Process-wide runtime set-up for fast CPU inference and training.
#pragma once

namespace eto {

// Call once at program start (the CLI and the tests do):
//  * keeps glibc from returning freed memory to the OS after every large tensor, which
//    costs 2.5-16x in eager torch on our machines (DESIGN.md section 6);
//  * sets torch's intra-op thread count to `threads`, or to the number of cores when
//    threads <= 0 (torch defaults to 1 here).
void InitRuntime(int threads = 0);

// torch's current intra-op thread count.
int NumThreads();

// Sets torch's intra-op thread count (<= 0: the number of cores).
void SetNumThreads(int threads);

}  // namespace eto
