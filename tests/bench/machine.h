// Hardware limits measured in the same process as the benchmark figures, so
// every figure can be reported as a ratio to what this machine did today.
#pragma once

#include <cstddef>

namespace relight::bench {

// Best-of-`repeats` GFLOP/s of an m x m x m GEMM (2 m^3 flops) on all BLAS
// threads, single (float) or double precision.
double MeasureSgemmGflops(int m, int repeats);
double MeasureDgemmGflops(int m, int repeats);

// Best-of-`repeats` read bandwidth in GB/s (1e9 bytes/s) over a buffer of
// `bytes` (use several times the last-level cache), with `threads` threads
// each streaming its own contiguous share through 256-bit loads.
double MeasureReadGbps(std::size_t bytes, int threads, int repeats);

// Peak resident set size of this process so far, MiB.
double PeakRssMb();

}  // namespace relight::bench
