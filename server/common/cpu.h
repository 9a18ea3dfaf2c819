// What the CPU the process runs on can do, for kernels compiled for more
// than the build's baseline (x86-64) with __attribute__((target(...))) and
// chosen at run time.
#pragma once

namespace relight {

// AVX2 and FMA (Intel Haswell, AMD Zen and later). Checked once.
inline bool CpuHasAvx2Fma() {
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
}

}  // namespace relight
