// What the CPU the process runs on can do, for kernels compiled for more
// than the build's baseline (x86-64) with __attribute__((target(...))) and
// chosen at run time.
#pragma once

#include <cstdlib>
#include <string_view>

namespace relight {

// AVX2 and FMA (Intel Haswell, AMD Zen and later). Checked once. The
// environment variable RELIGHT_CPU_BASELINE=1 answers false, so tests run
// the baseline kernels on any machine.
inline bool CpuHasAvx2Fma() {
  static const bool has = [] {
    const char* baseline = std::getenv("RELIGHT_CPU_BASELINE");
    if (baseline != nullptr && std::string_view(baseline) == "1") return false;
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  }();
  return has;
}

}  // namespace relight
