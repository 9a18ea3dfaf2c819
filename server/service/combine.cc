#include "server/service/combine.h"

#include <immintrin.h>

#include <cstring>

#include "server/common/cpu.h"

namespace relight::service {
namespace {

// The channel pattern of k over 24 floats (8 triples): three vectors of
// k0 k1 k2 k0 k1 k2 k0 k1 | k2 k0 k1 k2 k0 k1 k2 k0 | k1 k2 k0 k1 k2 k0 k1 k2.
// kAdd false: the same arithmetic onto zeros instead of `o` (o is only
// written), so the first term of a sum is bit for bit what adding it to a
// zeroed array gives, without zeroing and re-reading the array.
template <bool kAdd>
__attribute__((target("avx2,fma"))) void AddScaledAvx2(float* o, const float* r, std::size_t values,
                                                       const engine::Rgb& k) {
  const __m256 k0 = _mm256_setr_ps(k[0], k[1], k[2], k[0], k[1], k[2], k[0], k[1]);
  const __m256 k1 = _mm256_setr_ps(k[2], k[0], k[1], k[2], k[0], k[1], k[2], k[0]);
  const __m256 k2 = _mm256_setr_ps(k[1], k[2], k[0], k[1], k[2], k[0], k[1], k[2]);
  std::size_t i = 0;
  for (; i + 24 <= values; i += 24) {
    _mm256_storeu_ps(o + i, _mm256_fmadd_ps(k0, _mm256_loadu_ps(r + i),
                                            kAdd ? _mm256_loadu_ps(o + i) : _mm256_setzero_ps()));
    _mm256_storeu_ps(o + i + 8,
                     _mm256_fmadd_ps(k1, _mm256_loadu_ps(r + i + 8),
                                     kAdd ? _mm256_loadu_ps(o + i + 8) : _mm256_setzero_ps()));
    _mm256_storeu_ps(o + i + 16,
                     _mm256_fmadd_ps(k2, _mm256_loadu_ps(r + i + 16),
                                     kAdd ? _mm256_loadu_ps(o + i + 16) : _mm256_setzero_ps()));
  }
  for (; i < values; ++i) o[i] = (kAdd ? o[i] : 0.0f) + k[i % 3] * r[i];
}

// Each of 8 points' value spread over its triple: the lanes 0 0 0 1 1 1 2 2 |
// 2 3 3 3 4 4 4 5 | 5 5 6 6 6 7 7 7 of the 8 values.
__attribute__((target("avx2,fma"))) void AddScaledWhiteAvx2(float* o, const float* r,
                                                            std::size_t points,
                                                            const engine::Rgb& k) {
  const __m256 k0 = _mm256_setr_ps(k[0], k[1], k[2], k[0], k[1], k[2], k[0], k[1]);
  const __m256 k1 = _mm256_setr_ps(k[2], k[0], k[1], k[2], k[0], k[1], k[2], k[0]);
  const __m256 k2 = _mm256_setr_ps(k[1], k[2], k[0], k[1], k[2], k[0], k[1], k[2]);
  const __m256i s0 = _mm256_setr_epi32(0, 0, 0, 1, 1, 1, 2, 2);
  const __m256i s1 = _mm256_setr_epi32(2, 3, 3, 3, 4, 4, 4, 5);
  const __m256i s2 = _mm256_setr_epi32(5, 5, 6, 6, 6, 7, 7, 7);
  std::size_t i = 0;
  for (; i + 8 <= points; i += 8) {
    const __m256 d = _mm256_loadu_ps(r + i);
    float* out = o + 3 * i;
    _mm256_storeu_ps(out,
                     _mm256_fmadd_ps(k0, _mm256_permutevar8x32_ps(d, s0), _mm256_loadu_ps(out)));
    _mm256_storeu_ps(
        out + 8, _mm256_fmadd_ps(k1, _mm256_permutevar8x32_ps(d, s1), _mm256_loadu_ps(out + 8)));
    _mm256_storeu_ps(
        out + 16, _mm256_fmadd_ps(k2, _mm256_permutevar8x32_ps(d, s2), _mm256_loadu_ps(out + 16)));
  }
  for (; i < points; ++i) {
    for (std::size_t c = 0; c < 3; ++c) o[3 * i + c] += k[c] * r[i];
  }
}

// The baseline: 4 floats a vector, 3 vectors (4 triples) a step, with the
// channel pattern k0 k1 k2 k0 | k1 k2 k0 k1 | k2 k0 k1 k2.
using V4 = float __attribute__((vector_size(16)));

V4 Load(const float* p) {
  V4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

template <bool kAdd = true>
void Axpy(float* o, const V4& kv, const V4& v) {
  const V4 x = (kAdd ? Load(o) : V4{0, 0, 0, 0}) + kv * v;
  std::memcpy(o, &x, sizeof x);
}

template <bool kAdd>
void AddScaledTo(float* o, const float* r, std::size_t triples, const engine::Rgb& k) {
  const std::size_t values = 3 * triples;
  if (CpuHasAvx2Fma()) {
    AddScaledAvx2<kAdd>(o, r, values, k);
    return;
  }
  const V4 k0 = {k[0], k[1], k[2], k[0]}, k1 = {k[1], k[2], k[0], k[1]},
           k2 = {k[2], k[0], k[1], k[2]};
  std::size_t i = 0;
  for (; i + 12 <= values; i += 12) {
    Axpy<kAdd>(o + i, k0, Load(r + i));
    Axpy<kAdd>(o + i + 4, k1, Load(r + i + 4));
    Axpy<kAdd>(o + i + 8, k2, Load(r + i + 8));
  }
  for (; i < values; ++i) o[i] = (kAdd ? o[i] : 0.0f) + k[i % 3] * r[i];
}

}  // namespace

void AddScaled(float* o, const float* r, std::size_t triples, const engine::Rgb& k) {
  AddScaledTo<true>(o, r, triples, k);
}

void SetScaled(float* o, const float* r, std::size_t triples, const engine::Rgb& k) {
  AddScaledTo<false>(o, r, triples, k);
}

void AddScaledWhite(float* o, const float* r, std::size_t points, const engine::Rgb& k) {
  if (CpuHasAvx2Fma()) {
    AddScaledWhiteAvx2(o, r, points, k);
    return;
  }
  const V4 k0 = {k[0], k[1], k[2], k[0]}, k1 = {k[1], k[2], k[0], k[1]},
           k2 = {k[2], k[0], k[1], k[2]};
  std::size_t i = 0;
  for (; i + 4 <= points; i += 4) {
    const V4 a = {r[i], r[i], r[i], r[i + 1]}, b = {r[i + 1], r[i + 1], r[i + 2], r[i + 2]},
             c = {r[i + 2], r[i + 3], r[i + 3], r[i + 3]};
    Axpy(o + 3 * i, k0, a);
    Axpy(o + 3 * i + 4, k1, b);
    Axpy(o + 3 * i + 8, k2, c);
  }
  for (; i < points; ++i) {
    for (std::size_t c = 0; c < 3; ++c) o[3 * i + c] += k[c] * r[i];
  }
}

}  // namespace relight::service
