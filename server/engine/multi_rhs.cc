#include "server/engine/multi_rhs.h"

#include <immintrin.h>

#include <algorithm>
#include <cstddef>

namespace relight::engine {
namespace {

#define RELIGHT_AVX2 __attribute__((target("avx2,fma")))

std::size_t Idx(int i, int j, int ld) {
  return static_cast<std::size_t>(i) + static_cast<std::size_t>(j) * static_cast<std::size_t>(ld);
}

// y[:, r0:r0+NR] -= M[:, j0:j0+nc] x[j0:j0+nc, r0:r0+NR], 16 rows (one
// cache line of each column) at a time: the columns stream from memory once
// (nc parallel sequential streams, prefetched a few lines ahead) and every
// loaded vector feeds NR fused multiply-adds. (24 rows, for 12
// accumulators, measured slower: the loads straddle cache lines.)
template <int NR>
RELIGHT_AVX2 void SweepN(int rows, int j0, int nc, const float* m, int ld, const float* x, float* y,
                         int r0, int ldx) {
  int i = 0;
  for (; i + 16 <= rows; i += 16) {
    __m256 acc0[NR], acc1[NR];
#pragma GCC unroll 4
    for (int r = 0; r < NR; ++r) {
      acc0[r] = _mm256_loadu_ps(y + Idx(i, r0 + r, ldx));
      acc1[r] = _mm256_loadu_ps(y + Idx(i + 8, r0 + r, ldx));
    }
    for (int c = 0; c < nc; ++c) {
      const float* col = m + Idx(i, j0 + c, ld);
      _mm_prefetch(reinterpret_cast<const char*>(col + 256), _MM_HINT_T0);
      const __m256 a0 = _mm256_loadu_ps(col);
      const __m256 a1 = _mm256_loadu_ps(col + 8);
#pragma GCC unroll 4
      for (int r = 0; r < NR; ++r) {
        const __m256 xv = _mm256_broadcast_ss(x + Idx(j0 + c, r0 + r, ldx));
        acc0[r] = _mm256_fnmadd_ps(a0, xv, acc0[r]);
        acc1[r] = _mm256_fnmadd_ps(a1, xv, acc1[r]);
      }
    }
#pragma GCC unroll 4
    for (int r = 0; r < NR; ++r) {
      _mm256_storeu_ps(y + Idx(i, r0 + r, ldx), acc0[r]);
      _mm256_storeu_ps(y + Idx(i + 8, r0 + r, ldx), acc1[r]);
    }
  }
  for (; i < rows; ++i) {
    for (int r = 0; r < NR; ++r) {
      float s = y[Idx(i, r0 + r, ldx)];
      for (int c = 0; c < nc; ++c) s -= m[Idx(i, j0 + c, ld)] * x[Idx(j0 + c, r0 + r, ldx)];
      y[Idx(i, r0 + r, ldx)] = s;
    }
  }
}

RELIGHT_AVX2 void UpdateN(int rows, int cols, const float* m, int ld, const float* x, float* y,
                          int nrhs, int ldx) {
  constexpr int kColumns = 8;  // columns streamed together
  for (int j0 = 0; j0 < cols; j0 += kColumns) {
    const int nc = std::min(kColumns, cols - j0);
    int r0 = 0;
    for (; r0 + 4 <= nrhs; r0 += 4) SweepN<4>(rows, j0, nc, m, ld, x, y, r0, ldx);
    switch (nrhs - r0) {
      case 3:
        SweepN<3>(rows, j0, nc, m, ld, x, y, r0, ldx);
        break;
      case 2:
        SweepN<2>(rows, j0, nc, m, ld, x, y, r0, ldx);
        break;
      case 1:
        SweepN<1>(rows, j0, nc, m, ld, x, y, r0, ldx);
        break;
      default:
        break;
    }
  }
}

RELIGHT_AVX2 float HorizontalSum(__m256 v) {
  const __m128 s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  const __m128 t = _mm_add_ps(s, _mm_movehl_ps(s, s));
  return _mm_cvtss_f32(_mm_add_ss(t, _mm_shuffle_ps(t, t, 1)));
}

// y[j0:j0+NC, r0:r0+NR] -= M[:, j0:j0+NC]^T x[:, r0:r0+NR]: NC columns of M
// stream down together, each dotted with NR right-hand sides, 8 U rows per
// step (U partial sums per dot product, so a single right-hand side still
// has enough independent multiply-adds in flight to keep up with memory).
template <int NC, int NR, int U = 1>
RELIGHT_AVX2 void DotT(int rows, int j0, const float* m, int ld, const float* x, float* y, int r0,
                       int ldx) {
  __m256 acc[NC][NR][U];
#pragma GCC unroll 4
  for (int c = 0; c < NC; ++c)
#pragma GCC unroll 4
    for (int r = 0; r < NR; ++r)
#pragma GCC unroll 2
      for (int u = 0; u < U; ++u) acc[c][r][u] = _mm256_setzero_ps();
  int i = 0;
  for (; i + 8 * U <= rows; i += 8 * U) {
    __m256 xv[NR][U];
#pragma GCC unroll 4
    for (int r = 0; r < NR; ++r)
#pragma GCC unroll 2
      for (int u = 0; u < U; ++u) xv[r][u] = _mm256_loadu_ps(x + Idx(i + 8 * u, r0 + r, ldx));
#pragma GCC unroll 4
    for (int c = 0; c < NC; ++c) {
      if (U > 1 || (i & 15) == 0)
        _mm_prefetch(reinterpret_cast<const char*>(m + Idx(i + 256, j0 + c, ld)), _MM_HINT_T0);
#pragma GCC unroll 2
      for (int u = 0; u < U; ++u) {
        const __m256 a = _mm256_loadu_ps(m + Idx(i + 8 * u, j0 + c, ld));
#pragma GCC unroll 4
        for (int r = 0; r < NR; ++r) acc[c][r][u] = _mm256_fmadd_ps(a, xv[r][u], acc[c][r][u]);
      }
    }
  }
  for (int c = 0; c < NC; ++c) {
    for (int r = 0; r < NR; ++r) {
      __m256 sum = acc[c][r][0];
      for (int u = 1; u < U; ++u) sum = _mm256_add_ps(sum, acc[c][r][u]);
      float s = HorizontalSum(sum);
      for (int k = i; k < rows; ++k) s += m[Idx(k, j0 + c, ld)] * x[Idx(k, r0 + r, ldx)];
      y[Idx(j0 + c, r0 + r, ldx)] -= s;
    }
  }
}

// Groups of 4 columns (4 parallel sequential streams) against groups of 3
// right-hand sides (12 accumulators), ending 2 + 2 rather than 3 + 1. (Pairs
// of columns against 4 right-hand sides measured slower: too few streams.)
RELIGHT_AVX2 void UpdateT(int rows, int cols, const float* m, int ld, const float* x, float* y,
                          int nrhs, int ldx) {
  int j0 = 0;
  for (; j0 + 4 <= cols; j0 += 4) {
    for (int r0 = 0; r0 < nrhs;) {
      const int left = nrhs - r0;
      if (left >= 3 && left != 4) {
        DotT<4, 3>(rows, j0, m, ld, x, y, r0, ldx);
        r0 += 3;
      } else if (left >= 2) {
        DotT<4, 2>(rows, j0, m, ld, x, y, r0, ldx);
        r0 += 2;
      } else {  // 16 rows a step: 0.7-0.8x the time of 8 (one core, 4000 x 4000)
        DotT<4, 1, 2>(rows, j0, m, ld, x, y, r0, ldx);
        r0 += 1;
      }
    }
  }
  for (; j0 < cols; ++j0) {
    int r0 = 0;
    for (; r0 + 2 <= nrhs; r0 += 2) DotT<1, 2>(rows, j0, m, ld, x, y, r0, ldx);
    if (r0 < nrhs) DotT<1, 1>(rows, j0, m, ld, x, y, r0, ldx);
  }
}

bool HasMultiRhsKernelsImpl() {
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}

}  // namespace

bool HasMultiRhsKernels() {
  static const bool has = HasMultiRhsKernelsImpl();
  return has;
}

namespace {

// Each form walks the stored triangle down its columns (contiguous), so
// the inner loops vectorize: column (axpy) updates when op(A) = A, dot
// products down the columns when op(A) = A^T.
RELIGHT_AVX2 void LeafKernel(char uplo, char trans, int n, const float* a, int ld, float* x,
                             int nrhs, int ldx) {
  const bool t = trans != 'N';
  const bool lower = (uplo == 'L') != t;  // op(A) is lower triangular: forward substitution
  for (int r = 0; r < nrhs; ++r) {
    float* xr = x + Idx(0, r, ldx);
    if (lower && !t) {  // A lower: x_k /= A(k,k), then x[k+1:] -= A[k+1:, k] x_k
      for (int k = 0; k < n; ++k) {
        const float xk = xr[k] /= a[Idx(k, k, ld)];
        const float* col = a + Idx(0, k, ld);
        for (int i = k + 1; i < n; ++i) xr[i] -= col[i] * xk;
      }
    } else if (lower) {  // op(A) = A^T, A upper: x_i -= A[0:i, i] . x[0:i]
      for (int i = 0; i < n; ++i) {
        const float* col = a + Idx(0, i, ld);
        float s = 0;
        for (int k = 0; k < i; ++k) s += col[k] * xr[k];
        xr[i] = (xr[i] - s) / col[i];
      }
    } else if (!t) {  // A upper: backward, x_k /= A(k,k), then x[:k] -= A[:k, k] x_k
      for (int k = n - 1; k >= 0; --k) {
        const float xk = xr[k] /= a[Idx(k, k, ld)];
        const float* col = a + Idx(0, k, ld);
        for (int i = 0; i < k; ++i) xr[i] -= col[i] * xk;
      }
    } else {  // op(A) = A^T, A lower: backward, x_i -= A[i+1:, i] . x[i+1:]
      for (int i = n - 1; i >= 0; --i) {
        const float* col = a + Idx(0, i, ld);
        float s = 0;
        for (int k = i + 1; k < n; ++k) s += col[k] * xr[k];
        xr[i] = (xr[i] - s) / col[i];
      }
    }
  }
}

}  // namespace

void MultiRhsUpdate(char trans, int rows, int cols, const float* m, int ld, const float* x,
                    float* y, int nrhs, int ldx) {
  if (rows == 0 || cols == 0 || nrhs == 0) return;
  if (trans == 'N') {
    UpdateN(rows, cols, m, ld, x, y, nrhs, ldx);
  } else {
    UpdateT(rows, cols, m, ld, x, y, nrhs, ldx);
  }
}

void MultiRhsTriangularLeaf(char uplo, char trans, int n, const float* a, int ld, float* x,
                            int nrhs, int ldx) {
  LeafKernel(uplo, trans, n, a, ld, x, nrhs, ldx);
}

}  // namespace relight::engine
