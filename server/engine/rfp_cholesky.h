// RfpCholesky<T>: a symmetric positive definite matrix held in LAPACK's
// rectangular full packed (RFP) format, factored in place as L L^T, and solved
// against one or many right-hand sides.
//
// Storage: TRANSR='N', UPLO='L', exactly n(n+1)/2 scalars (no padding), as in
// LAPACK's ?pftrf. With n1 = n - n/2 and n2 = n/2 the array holds three dense
// pieces that BLAS can address with one leading dimension ld:
//   T1  n1 x n1 lower triangle  = A[0:n1, 0:n1]      (L11 after factoring)
//   S   n2 x n1 rectangle       = A[n1:n, 0:n1]      (L21)
//   T2  n2 x n2 upper triangle  = A[n1:n, n1:n]^T    (L22^T)
// ld = n + 1 for even n, n for odd n. See docs/solver.md for the picture.
//
// Factorization is a recursive blocked Cholesky whose work is all level-3
// LAPACK/BLAS calls (?potrf on blocks, ?trsm, ?syrk), so it runs at close to
// GEMM speed on half the memory; it reports progress and polls a cancellation
// token between calls. Solves are a recursive blocked triangular solve on the
// pieces: off-diagonal blocks go through ?gemv (one right-hand side) or ?gemm
// (many), which OpenBLAS threads, and only small diagonal blocks through
// ?trsv / ?trsm. ?potrs / ?pftrs with one column run through ?trsm and are
// several times slower, and one ?trsv over the whole triangle runs on one core.
//
// Thread safety: const methods (Solve*) may run concurrently from many
// threads; Set/Factorize require exclusive access. Move-only.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "server/common/status.h"
#include "server/engine/factor_hooks.h"
#include "server/engine/huge_buffer.h"

namespace relight::engine {

template <typename T>
class RfpCholesky {
 public:
  RfpCholesky() = default;
  // Allocates an uninitialised n x n matrix; every element of the lower
  // triangle must be written with Set() before Factorize().
  explicit RfpCholesky(int n);

  // Wraps an existing RFP array (for example one read back from storage).
  // REQUIRES: data.size() == n(n+1)/2.
  static StatusOr<RfpCholesky> FromRfpArray(int n, bool factored, HugeBuffer<T> data);

  int n() const { return n_; }
  bool factored() const { return factored_; }

  // Index into the RFP array of element (i, j) of the full matrix, i >= j.
  std::size_t Index(int i, int j) const {
    if (j < n1_) {
      return i < n1_ ? t1_ + static_cast<std::size_t>(i) + static_cast<std::size_t>(j) * ld_
                     : s_ + static_cast<std::size_t>(i - n1_) + static_cast<std::size_t>(j) * ld_;
    }
    return t2_ + static_cast<std::size_t>(j - n1_) + static_cast<std::size_t>(i - n1_) * ld_;
  }
  // REQUIRES: i >= j, not factored.
  void Set(int i, int j, T value) { data_[Index(i, j)] = value; }
  // Element (i, j), i >= j, of the matrix (before Factorize) or of L (after).
  T Get(int i, int j) const { return data_[Index(i, j)]; }

  // Factors the matrix in place into L L^T.
  // On success: factored() is true. On failure the contents are unspecified
  // and factored() stays false, so a failed factor can never be solved with:
  //   FAILED_PRECONDITION naming the first non-positive leading minor (the
  //     matrix is not numerically positive definite); *failed_row (if not
  //     null) is then set to that row, 0-based;
  //   CANCELLED when hooks.cancel fired.
  Status Factorize(const JobHooks& hooks = {}, int* failed_row = nullptr);

  // Solves L L^T x = b in place for one right-hand side of length n.
  // REQUIRES: factored().
  void Solve(T* x) const;
  // Solves for `nrhs` right-hand sides stored column-major in b (n x nrhs,
  // leading dimension ldb >= n), in place. REQUIRES: factored(). In float,
  // 2..kMaxMultiRhs columns use the few-right-hand-side kernels
  // (multi_rhs.h) on up to `threads` threads (0: every core; 1: only the
  // calling thread, for callers that solve several factors at once); other
  // counts go through OpenBLAS (see the .cc for figures).
  void SolveMany(T* b, int nrhs, int ldb, int threads = 0) const;
  static constexpr int kMaxMultiRhs = 32;
  // Below this order the factor fits in cache and OpenBLAS's packed level-3
  // kernels win; above it the few-right-hand-side kernels do (measured at
  // n = 2000 and 4000: docs/performance.md, "Small batches").
  static constexpr int kMinMultiRhsOrder = 3000;
  // One factor's share of SolveTogether: nrhs columns of b (leading
  // dimension ldb >= the factor's n), solved in place.
  struct Columns {
    const RfpCholesky* factor;
    T* b;
    int nrhs;
    int ldb;
  };
  // Solves several factors at once, each for its own columns, with up to
  // `threads` threads (0: every core) working on all of them: each factor's
  // recursive solve is recorded as a list of steps, every update is cut into
  // chunks that any thread may run, and a thread with nothing left in one
  // factor's current step (its leaf, say) takes chunks of another's. This
  // is the path of one dense RGB request (one column on each of three
  // factors): one factor after another through OpenBLAS's threaded ?gemv
  // leaves the cores idle in every small ?trsv and in each call's start and
  // end (docs/performance.md, "Solver"). Same results, bit for bit, as
  // SolveMany on one thread. REQUIRES: every factor factored(); at most 8
  // parts. Unless every part has UsesMultiRhsKernels(nrhs, 1) (so always in
  // double), the parts go through SolveMany one after another instead.
  static void SolveTogether(const Columns* parts, int count, int threads = 0);
  // Whether SolveMany(nrhs, threads) takes the few-right-hand-side kernels:
  // 2..kMaxMultiRhs columns, or one column on one thread (a piece of a
  // batch spread over the cores, where a ?gemv would compete for them).
  bool UsesMultiRhsKernels(int nrhs, int threads = 0) const;

  // The raw RFP array (n(n+1)/2 scalars), for storage and tests.
  const HugeBuffer<T>& data() const { return data_; }
  std::size_t size_bytes() const { return data_.size_bytes(); }

  static constexpr std::size_t PackedSize(int n) {
    return static_cast<std::size_t>(n) * (static_cast<std::size_t>(n) + 1) / 2;
  }

 private:
  void InitLayout();
  // The L L^T solve of SolveMany on the three pieces, for any nrhs.
  void SolvePieces(T* b, int nrhs, int ldb) const;

  int n_ = 0;
  int n1_ = 0;  // order of T1
  int n2_ = 0;  // order of T2
  int ld_ = 1;
  std::size_t t1_ = 0, s_ = 0, t2_ = 0;  // offsets of the three pieces
  bool factored_ = false;
  HugeBuffer<T> data_;
};

extern template class RfpCholesky<float>;
extern template class RfpCholesky<double>;

// The BLAS kernel OpenBLAS selected ("Haswell", "SkylakeX", ...), its thread
// count, and a setter the server uses to size BLAS threads with its own.
std::string BlasCoreName();
int BlasNumThreads();
void SetBlasNumThreads(int num_threads);

}  // namespace relight::engine
