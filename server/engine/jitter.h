// Deterministic jitter for stratified sampling: the form factors' and the
// point factors' visibility rays put one point in each cell of a k x k grid
// on a patch, offset by a hash of (patch, cell), so the same scene always
// traces the same rays (results are bit-for-bit reproducible) without a
// random generator's state to share between threads.
#pragma once

#include <cstdint>

namespace relight::engine {

// SplitMix64's finalizer: a well-mixed 64-bit hash of x.
inline uint64_t SplitMix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

// The top 53 bits of h as a double in [0, 1).
inline double Unit(uint64_t h) { return double(h >> 11) * (1.0 / 9007199254740992.0); }

}  // namespace relight::engine
