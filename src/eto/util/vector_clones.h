#pragma once

// ETO_VECTOR_CLONES before a function compiles it twice, for AVX2 + FMA (x86-64-v3) and for
// the baseline, and picks the first the CPU runs when the program loads (GCC's
// target_clones). The project builds for the baseline x86-64, whose vectors are SSE2's 4
// floats; the hot loops of our own kernels get 8. (An AVX-512 clone of the refinement's window
// attention ran slower: its loops are one head, 8 or 16 floats, long.) Elsewhere (other
// compilers, other CPUs) it is nothing. The clones may round differently from each other
// (FMA contraction), as oneDNN's kernels do per CPU.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define ETO_VECTOR_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define ETO_VECTOR_CLONES
#endif
