#include "server/engine/rfp_cholesky.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "server/common/check.h"
#include "server/engine/blas.h"
#include "server/engine/multi_rhs.h"
#include "server/engine/parallel.h"

namespace relight::engine {
namespace {

// base + offset, for the RFP blocks' starts. An order-0 matrix has an empty
// buffer whose data() is null, and offsetting null is undefined behaviour
// (clang's UBSan rejects it) even though the kernels never touch an order-0
// matrix's storage; so null stays null.
template <typename T>
T* BlockStart(T* base, std::size_t offset) {
  return base == nullptr ? base : base + offset;
}

// Below this order a block is handed to LAPACK ?potrf whole. 512^3/3 flops is
// about 1 ms here, which bounds how long a cancel waits, while leaving blocks
// big enough for ?potrf's own parallel kernel.
constexpr int kFactorLeaf = 512;
// Leaves of the single-RHS solve: ?trsv runs on one core in OpenBLAS while
// ?gemv uses all of them, so the triangles are split until their diagonal
// blocks (the only ?trsv work) are a few percent of the bytes. 256 measured
// best at n = 4000 and 8000 (docs/performance.md).
constexpr int kSolveLeaf = 256;

// Splits an order-n block so the first part is a multiple of 64 (cache- and
// kernel-friendly offsets) and roughly half.
int SplitPoint(int n) { return std::max(64, (n / 2) / 64 * 64); }

// Flop counts for progress: potrf n^3/3, trsm m*n^2, syrk n^2*k.
double PotrfFlops(double n) { return n * n * n / 3.0; }

// Runs the level-3 calls of one factorization, accounting flops for progress
// and polling the cancellation token between calls.
template <typename T>
class Factorizer {
 public:
  Factorizer(const JobHooks& hooks, double total_flops) : hooks_(hooks), total_(total_flops) {}

  // Recursive Cholesky of the order-n block at a (column-major, leading
  // dimension ld), lower (A = L L^T) or upper (A = U^T U) triangle. `offset`
  // is the block's first row in the whole matrix, for error reports.
  Status Factor(char uplo, T* a, int n, int ld, int offset) {
    if (n == 0) return OkStatus();
    RELIGHT_RETURN_IF_ERROR(CheckCancelled());
    if (n <= kFactorLeaf) {
      const int info = blas::Ops<T>::potrf(uplo, n, a, ld);
      if (info > 0) {
        failed_row_ = offset + info - 1;
        return FailedPreconditionError(
            "matrix is not numerically positive definite: leading minor of order " +
            std::to_string(offset + info) + " is not positive");
      }
      if (info < 0) return InternalError("?potrf argument " + std::to_string(-info) + " invalid");
      Done(PotrfFlops(n));
      return OkStatus();
    }
    const int m = SplitPoint(n);
    const int r = n - m;
    T* a11 = a;
    T* a22 = a + m + static_cast<std::size_t>(m) * ld;
    RELIGHT_RETURN_IF_ERROR(Factor(uplo, a11, m, ld, offset));
    RELIGHT_RETURN_IF_ERROR(CheckCancelled());
    if (uplo == 'L') {  // A21 := A21 L11^-T ; A22 -= A21 A21^T
      T* a21 = a + m;
      blas::Ops<T>::trsm_right('L', 'T', r, m, a11, ld, a21, ld);
      Done(double(r) * m * m);
      blas::Ops<T>::syrk('L', 'N', r, m, T(-1), a21, ld, T(1), a22, ld);
    } else {  // A12 := U11^-T A12 ; A22 -= A12^T A12
      T* a12 = a + static_cast<std::size_t>(m) * ld;
      blas::Ops<T>::trsm_left('U', 'T', m, r, a11, ld, a12, ld);
      Done(double(r) * m * m);
      blas::Ops<T>::syrk('U', 'T', r, m, T(-1), a12, ld, T(1), a22, ld);
    }
    Done(double(r) * r * m);
    return Factor(uplo, a22, r, ld, offset + m);
  }

  // Cholesky of a whole RFP array given its three pieces (see the header):
  // the four steps of LAPACK ?pftrf, with both ?potrf steps recursive and the
  // big ?trsm / ?syrk split into panels so progress and cancellation are
  // never more than a fraction of a second apart.
  Status FactorRfp(T* t1, T* s, T* t2, int n1, int n2, int ld) {
    RELIGHT_RETURN_IF_ERROR(Factor('L', t1, n1, ld, 0));
    constexpr int kPanel = 1024;
    for (int r0 = 0; r0 < n2; r0 += kPanel) {  // S := S L11^-T, block rows
      RELIGHT_RETURN_IF_ERROR(CheckCancelled());
      const int rows = std::min(kPanel, n2 - r0);
      blas::Ops<T>::trsm_right('L', 'T', rows, n1, t1, ld, s + r0, ld);
      Done(double(rows) * n1 * n1);
    }
    for (int c0 = 0; c0 < n2; c0 += kPanel) {  // T2 -= S S^T (upper), block columns
      RELIGHT_RETURN_IF_ERROR(CheckCancelled());
      const int cols = std::min(kPanel, n2 - c0);
      T* t2_cols = t2 + static_cast<std::size_t>(c0) * ld;
      if (c0 > 0) {  // rows [0, c0) of these columns: -S[0:c0] S[c0:c0+cols]^T
        blas::Ops<T>::gemm('N', 'T', c0, cols, n1, T(-1), s, ld, s + c0, ld, T(1), t2_cols, ld);
      }
      blas::Ops<T>::syrk('U', 'N', cols, n1, T(-1), s + c0, ld, T(1), t2_cols + c0, ld);
      Done((2.0 * c0 + cols) * cols * n1);  // gemm 2*c0*cols*n1 + syrk cols^2*n1
    }
    return Factor('U', t2, n2, ld, n1);
  }

  int failed_row() const { return failed_row_; }

 private:
  Status CheckCancelled() const {
    return hooks_.cancelled() ? CancelledError("factorization cancelled") : OkStatus();
  }
  void Done(double flops) {
    done_ += flops;
    hooks_.Report(std::min(1.0, done_ / total_));
  }

  const JobHooks& hooks_;
  double total_;
  double done_ = 0;
  int failed_row_ = -1;
};

// The BLAS kernels of the solve: y -= op(M) x for the rows x cols block M
// (leading dimension ld) with nrhs columns in x and y (leading dimension
// ldx), and the triangular leaves.
struct BlasKernels {
  static constexpr int kLeaf = kSolveLeaf;
  template <typename T>
  void Update(char trans, int rows, int cols, const T* m, int ld, const T* x, T* y, int nrhs,
              int ldx) const {
    if (rows == 0 || cols == 0) return;
    const int out_rows = trans == 'N' ? rows : cols;
    const int inner = trans == 'N' ? cols : rows;
    if (nrhs == 1) {
      blas::Ops<T>::gemv(trans, rows, cols, T(-1), m, ld, x, T(1), y);
    } else {
      blas::Ops<T>::gemm(trans, 'N', out_rows, nrhs, inner, T(-1), m, ld, x, ldx, T(1), y, ldx);
    }
  }
  template <typename T>
  void Leaf(char uplo, char trans, int n, const T* a, int ld, T* x, int nrhs, int ldx) const {
    if (nrhs == 1) {
      blas::Ops<T>::trsv(uplo, trans, n, a, ld, x);
    } else {
      blas::Ops<T>::trsm_left(uplo, trans, n, nrhs, a, ld, x, ldx);
    }
  }
};

// The few-right-hand-side kernels (multi_rhs.h), float only, one thread.
struct MultiRhsKernels {
  static constexpr int kLeaf = 64;
  void Update(char trans, int rows, int cols, const float* m, int ld, const float* x, float* y,
              int nrhs, int ldx) const {
    MultiRhsUpdate(trans, rows, cols, m, ld, x, y, nrhs, ldx);
  }
  void Leaf(char uplo, char trans, int n, const float* a, int ld, float* x, int nrhs,
            int ldx) const {
    MultiRhsTriangularLeaf(uplo, trans, n, a, ld, x, nrhs, ldx);
  }
};

// In-place triangular solve op(A) X = B for the order-n triangle at a, with
// nrhs right-hand sides in x (column-major, leading dimension ldx). uplo is
// the stored triangle, trans whether op(A) = A^T: forward substitution when
// op(A) is lower, backward when upper. The recursion puts almost all bytes of
// the triangle through ?gemv / ?gemm, which OpenBLAS threads, and leaves only
// small diagonal blocks to ?trsv / ?trsm.
template <typename K, typename T>
void TriangularSolve(const K& k, char uplo, char trans, const T* a, int n, int ld, T* x, int nrhs,
                     int ldx) {
  if (n == 0) return;
  if (n <= K::kLeaf) {
    k.Leaf(uplo, trans, n, a, ld, x, nrhs, ldx);
    return;
  }
  const int m = SplitPoint(n);
  const int r = n - m;
  const T* a11 = a;
  const T* a22 = a + m + static_cast<std::size_t>(m) * ld;
  const T* a21 = a + m;                                 // lower storage
  const T* a12 = a + static_cast<std::size_t>(m) * ld;  // upper storage
  const bool forward = (uplo == 'L') == (trans == 'N');
  // Off-diagonal block as it appears in op(A), with its BLAS transpose flag.
  const T* off = uplo == 'L' ? a21 : a12;
  const int off_rows = uplo == 'L' ? r : m;
  const int off_cols = uplo == 'L' ? m : r;
  T* x1 = x;
  T* x2 = x + m;
  if (forward) {  // x2 -= op(A)21 x1, op(A)21 = A21 (L,N) or A12^T (U,T)
    TriangularSolve(k, uplo, trans, a11, m, ld, x1, nrhs, ldx);
    k.Update(trans, off_rows, off_cols, off, ld, x1, x2, nrhs, ldx);
    TriangularSolve(k, uplo, trans, a22, r, ld, x2, nrhs, ldx);
  } else {  // x1 -= op(A)12 x2, op(A)12 = A12 (U,N) or A21^T (L,T)
    TriangularSolve(k, uplo, trans, a22, r, ld, x2, nrhs, ldx);
    k.Update(trans, off_rows, off_cols, off, ld, x2, x1, nrhs, ldx);
    TriangularSolve(k, uplo, trans, a11, m, ld, x1, nrhs, ldx);
  }
}

// The L L^T solve on the three RFP pieces (T1 = L11, S = L21, T2 = L22^T).
template <typename K, typename T>
void SolveRfp(const K& k, const T* t1, const T* s, const T* t2, int n1, int n2, int ld, T* b,
              int nrhs, int ldb) {
  T* b1 = b;
  T* b2 = b + n1;
  // L Y = B:   Y1 = L11^-1 B1;  B2 -= L21 Y1;  Y2 = L22^-1 B2  (L22 = T2^T)
  TriangularSolve(k, 'L', 'N', t1, n1, ld, b1, nrhs, ldb);
  k.Update('N', n2, n1, s, ld, b1, b2, nrhs, ldb);
  TriangularSolve(k, 'U', 'T', t2, n2, ld, b2, nrhs, ldb);
  // L^T X = Y: X2 = L22^-T Y2;  Y1 -= L21^T X2;  X1 = L11^-T Y1
  TriangularSolve(k, 'U', 'N', t2, n2, ld, b2, nrhs, ldb);
  k.Update('T', n2, n1, s, ld, b2, b1, nrhs, ldb);
  TriangularSolve(k, 'L', 'T', t1, n1, ld, b1, nrhs, ldb);
}

// The few-right-hand-side solve recorded instead of run: the recursion
// appends its leaves and updates, in order, to a plan, and SolveTogether runs
// the plans of several factors at once. An update is split along op(M)'s
// rows into chunks of about kChunkBytes of M that any thread may run; the
// cuts fall on the kernels' own row (16) and column (4) groups, so a chunked
// update computes exactly what one MultiRhsUpdate call over it does.
struct SolveStep {
  bool leaf;
  char uplo;       // leaf: the stored triangle
  char trans;      // leaf: op(A) = A^T; update: op(M) = M^T
  int rows, cols;  // update: M's shape; leaf: the order in rows
  const float* m;
  int ld;
  const float* x;  // update only
  float* y;        // update: y -= op(M) x; leaf: the right-hand sides
  int nrhs, ldx;
  int chunks;

  void Run(int chunk) const {
    if (leaf) {
      MultiRhsTriangularLeaf(uplo, trans, rows, m, ld, y, nrhs, ldx);
      return;
    }
    const bool by_rows = trans == 'N';
    const int out = by_rows ? rows : cols;
    const int unit = by_rows ? 16 : 4;
    const int o0 =
        chunk == 0 ? 0 : static_cast<int>(std::int64_t{out} * chunk / chunks) / unit * unit;
    const int o1 = chunk + 1 == chunks
                       ? out
                       : static_cast<int>(std::int64_t{out} * (chunk + 1) / chunks) / unit * unit;
    if (by_rows) {
      MultiRhsUpdate('N', o1 - o0, cols, m + o0, ld, x, y + o0, nrhs, ldx);
    } else {
      MultiRhsUpdate('T', rows, o1 - o0, m + static_cast<std::size_t>(o0) * ld, ld, x, y + o0, nrhs,
                     ldx);
    }
  }
};

struct PlanKernels {
  static constexpr int kLeaf = MultiRhsKernels::kLeaf;
  static constexpr std::size_t kChunkBytes = 256 << 10;
  // A y -= M x chunk reads this many rows of each of M's columns: shorter
  // column pieces defeat the hardware prefetcher.
  static constexpr int kMinChunkRows = 512;
  std::vector<SolveStep>* plan;

  void Update(char trans, int rows, int cols, const float* m, int ld, const float* x, float* y,
              int nrhs, int ldx) const {
    if (rows == 0 || cols == 0) return;
    const int groups = trans == 'N' ? std::max(1, rows / kMinChunkRows) : (cols + 3) / 4;
    const std::size_t bytes = static_cast<std::size_t>(rows) * cols * sizeof(float);
    const int chunks = static_cast<int>(std::clamp<std::size_t>(
        (bytes + kChunkBytes - 1) / kChunkBytes, 1, static_cast<std::size_t>(groups)));
    plan->push_back({false, 'L', trans, rows, cols, m, ld, x, y, nrhs, ldx, chunks});
  }
  void Leaf(char uplo, char trans, int n, const float* a, int ld, float* x, int nrhs,
            int ldx) const {
    plan->push_back({true, uplo, trans, n, n, a, ld, nullptr, x, nrhs, ldx, 1});
  }
};

// Runs several factors' plans on the calling thread and the helper threads.
// Each factor's steps run in order (a step starts when every chunk of the
// one before is done). A thread takes the next unclaimed chunk of its own
// ("home") factor, or else of the least advanced other one, so with three
// factors on two cores each core streams a factor of its own and both share
// the third, and while one thread runs a factor's leaf the other streams
// updates. No thread waits on a thread that never came: a participant that
// arrives late finds less, or nothing, left to do. Threads that find
// nothing to claim (every chunk of every current step taken) spin briefly,
// then yield.
class TeamSolve {
 public:
  explicit TeamSolve(std::vector<std::vector<SolveStep>> plans)
      : plans_(std::move(plans)), state_(plans_.size()) {
    for (std::size_t f = 0; f < plans_.size(); ++f) {
      state_[f].counters = std::make_unique<Counters[]>(plans_[f].size());
    }
  }

  void Participate() {
    const int nf = static_cast<int>(plans_.size());
    // Each participant streams a factor of its own while it can (no two
    // threads on one block), then helps the least advanced of the others.
    const int home = arrivals_.fetch_add(1, std::memory_order_relaxed) % std::max(1, nf);
    for (int idle = 0;;) {
      // The home factor, then the others by progress, least advanced first.
      int order[kMaxFactors];
      int steps[kMaxFactors];
      int live = 0;
      for (int f = 0; f < nf; ++f) {
        const int s = state_[static_cast<std::size_t>(f)].step.load(std::memory_order_acquire);
        const int total = static_cast<int>(plans_[static_cast<std::size_t>(f)].size());
        if (s == total) continue;
        steps[f] = s;
        int at = live++;
        const auto ahead = [&](int g) {
          if (g == home) return false;
          if (f == home) return true;
          return std::int64_t{steps[g]} * total >
                 std::int64_t{s} * static_cast<int>(plans_[static_cast<std::size_t>(g)].size());
        };
        for (; at > 0 && ahead(order[at - 1]); --at) order[at] = order[at - 1];
        order[at] = f;
      }
      if (live == 0) return;
      bool worked = false;
      for (int i = 0; i < live && !worked; ++i) {
        const auto f = static_cast<std::size_t>(order[i]);
        const auto s = static_cast<std::size_t>(steps[order[i]]);
        const SolveStep& step = plans_[f][s];
        Counters& c = state_[f].counters[s];
        const int chunk = c.next.fetch_add(1, std::memory_order_relaxed);
        if (chunk >= step.chunks) continue;
        step.Run(chunk);
        if (c.done.fetch_add(1, std::memory_order_acq_rel) + 1 == step.chunks) {
          state_[f].step.store(static_cast<int>(s) + 1, std::memory_order_release);
        }
        worked = true;
      }
      if (worked) {
        idle = 0;
      } else if (++idle < 256) {
        CpuRelax();
      } else {
        std::this_thread::yield();
      }
    }
  }

  static constexpr int kMaxFactors = 8;

 private:
  struct alignas(64) Counters {
    std::atomic<int> next{0};  // chunks claimed
    std::atomic<int> done{0};  // chunks finished
  };
  struct alignas(64) Factor {
    std::atomic<int> step{0};  // the step now running; plan size when finished
    std::unique_ptr<Counters[]> counters;
  };

  static void CpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
  }

  std::vector<std::vector<SolveStep>> plans_;
  std::vector<Factor> state_;
  std::atomic<int> arrivals_{0};
};

}  // namespace

template <typename T>
RfpCholesky<T>::RfpCholesky(int n) : n_(n), data_(PackedSize(n)) {
  InitLayout();
}

template <typename T>
void RfpCholesky<T>::InitLayout() {
  n2_ = n_ / 2;
  n1_ = n_ - n2_;
  const bool even = n_ % 2 == 0;
  ld_ = std::max(1, even ? n_ + 1 : n_);
  // Offsets from LAPACK ?pftrf (TRANSR='N', UPLO='L'):
  //   even: T1 -> a(1,0), T2 -> a(0,0), S -> a(k+1,0)
  //   odd:  T1 -> a(0,0), T2 -> a(0,1), S -> a(n1,0)
  t1_ = even ? 1 : 0;
  t2_ = even ? 0 : static_cast<std::size_t>(ld_);
  s_ = t1_ + static_cast<std::size_t>(n1_);
}

template <typename T>
StatusOr<RfpCholesky<T>> RfpCholesky<T>::FromRfpArray(int n, bool factored, HugeBuffer<T> data) {
  if (n < 0) return InvalidArgumentError("negative matrix order " + std::to_string(n));
  if (data.size() != PackedSize(n)) {
    return InvalidArgumentError("RFP array of order " + std::to_string(n) + " needs " +
                                std::to_string(PackedSize(n)) + " scalars, got " +
                                std::to_string(data.size()));
  }
  RfpCholesky m;
  m.n_ = n;
  m.data_ = std::move(data);
  m.InitLayout();
  m.factored_ = factored;
  return m;
}

template <typename T>
Status RfpCholesky<T>::Factorize(const JobHooks& hooks, int* failed_row) {
  if (factored_) return FailedPreconditionError("matrix is already factored");
  Factorizer<T> f(hooks, PotrfFlops(n_));
  Status status = f.FactorRfp(BlockStart(data_.data(), t1_), BlockStart(data_.data(), s_),
                              BlockStart(data_.data(), t2_), n1_, n2_, ld_);
  if (failed_row != nullptr) *failed_row = f.failed_row();
  RELIGHT_RETURN_IF_ERROR(status);
  // ?potrf stops at a non-positive pivot but lets NaN through; a factor with a
  // non-finite diagonal must never be used.
  for (int i = 0; i < n_; ++i) {
    const T d = Get(i, i);
    if (!(d > T(0)) || !std::isfinite(d)) {
      if (failed_row != nullptr) *failed_row = i;
      return FailedPreconditionError("factor diagonal " + std::to_string(i) + " is " +
                                     std::to_string(d) + ": matrix is not positive definite");
    }
  }
  factored_ = true;
  hooks.Report(1.0);
  return OkStatus();
}

template <typename T>
void RfpCholesky<T>::Solve(T* x) const {
  SolveMany(x, 1, std::max(1, n_));
}

template <typename T>
bool RfpCholesky<T>::UsesMultiRhsKernels(int nrhs, int threads) const {
  const bool columns_fit = (nrhs > 1 && nrhs <= kMaxMultiRhs) || (nrhs == 1 && threads == 1);
  return std::is_same_v<T, float> && columns_fit && n_ >= kMinMultiRhsOrder && HasMultiRhsKernels();
}

template <typename T>
void RfpCholesky<T>::SolveMany(T* b, int nrhs, int ldb, int threads) const {
  if (n_ == 0 || nrhs == 0) return;
  // OpenBLAS's ?gemm/?trsm (0.3.21, Haswell kernels) are efficient only when
  // the number of right-hand sides is a multiple of 16: at n = 8000 one
  // factor takes 26 ms for 8 columns, 41 ms for 12 and 21 ms for 16 (the
  // edge kernels run near single-core speed), while one column through the
  // ?gemv path takes 4.7 ms. So up to kLoopColumns columns are solved one by
  // one, and other counts are padded with zero columns to a multiple of 16.
  //
  // In float, 2..kMaxMultiRhs columns take the few-right-hand-side kernels
  // instead (multi_rhs.h), which stream the factor once per call without
  // packing: one factor at n = 8000, 8 columns, takes 20.6 ms on one core and
  // 16.9 ms split over two (each core streaming the factor for half the
  // columns), against 26 ms through OpenBLAS. RadiositySystem runs its
  // channel factors side by side with threads = 1, which is the better use
  // of two cores (docs/performance.md).
  if constexpr (std::is_same_v<T, float>) {
    if (UsesMultiRhsKernels(nrhs, threads)) {
      const int parts = std::min({threads > 0 ? threads : HardwareThreads(), (nrhs + 1) / 2});
      RunOnAllCores(parts, [&](int p) {
        const int c0 = nrhs * p / parts, c1 = nrhs * (p + 1) / parts;
        SolveRfp(MultiRhsKernels{}, BlockStart(data_.data(), t1_), BlockStart(data_.data(), s_),
                 BlockStart(data_.data(), t2_), n1_, n2_, ld_,
                 b + static_cast<std::size_t>(c0) * ldb, c1 - c0, ldb);
      });
      return;
    }
  }
  constexpr int kLoopColumns = 4;
  constexpr int kPadTo = 16;
  if (nrhs > 1 && nrhs <= kLoopColumns) {
    for (int c = 0; c < nrhs; ++c) SolvePieces(b + static_cast<std::size_t>(c) * ldb, 1, ldb);
    return;
  }
  if (nrhs > 1 && nrhs % kPadTo != 0) {
    const int padded = (nrhs + kPadTo - 1) / kPadTo * kPadTo;
    thread_local HugeBuffer<T> scratch;
    const std::size_t size = static_cast<std::size_t>(n_) * padded;
    if (scratch.size() < size) scratch = HugeBuffer<T>(size);
    for (int c = 0; c < nrhs; ++c) {
      std::copy(b + static_cast<std::size_t>(c) * ldb, b + static_cast<std::size_t>(c) * ldb + n_,
                scratch.data() + static_cast<std::size_t>(c) * n_);
    }
    std::fill(scratch.data() + static_cast<std::size_t>(nrhs) * n_, scratch.data() + size, T(0));
    SolvePieces(scratch.data(), padded, n_);
    for (int c = 0; c < nrhs; ++c) {
      std::copy(scratch.data() + static_cast<std::size_t>(c) * n_,
                scratch.data() + static_cast<std::size_t>(c + 1) * n_,
                b + static_cast<std::size_t>(c) * ldb);
    }
    return;
  }
  SolvePieces(b, nrhs, ldb);
}

template <typename T>
void RfpCholesky<T>::SolveTogether(const Columns* parts, int count, int threads) {
  CHECK_LE(count, TeamSolve::kMaxFactors);
  bool kernels = std::is_same_v<T, float>;
  for (int k = 0; k < count; ++k) {
    CHECK(parts[k].factor->factored());
    kernels = kernels && parts[k].factor->UsesMultiRhsKernels(parts[k].nrhs, 1);
  }
  if constexpr (std::is_same_v<T, float>) {
    if (kernels) {
      std::vector<std::vector<SolveStep>> plans(static_cast<std::size_t>(count));
      for (int k = 0; k < count; ++k) {
        const RfpCholesky& f = *parts[k].factor;
        const float* base = f.data_.data();
        SolveRfp(PlanKernels{&plans[static_cast<std::size_t>(k)]}, BlockStart(base, f.t1_),
                 BlockStart(base, f.s_), BlockStart(base, f.t2_), f.n1_, f.n2_, f.ld_, parts[k].b,
                 parts[k].nrhs, parts[k].ldb);
      }
      TeamSolve team(std::move(plans));
      RunOnAllCores(std::min(threads > 0 ? threads : HardwareThreads(), HardwareThreads()),
                    [&](int) { team.Participate(); });
      return;
    }
  }
  for (int k = 0; k < count; ++k)
    parts[k].factor->SolveMany(parts[k].b, parts[k].nrhs, parts[k].ldb);
}

template <typename T>
void RfpCholesky<T>::SolvePieces(T* b, int nrhs, int ldb) const {
  SolveRfp(BlasKernels{}, BlockStart(data_.data(), t1_), BlockStart(data_.data(), s_),
           BlockStart(data_.data(), t2_), n1_, n2_, ld_, b, nrhs, ldb);
}

template class RfpCholesky<float>;
template class RfpCholesky<double>;

std::string BlasCoreName() {
  const char* name = openblas_get_corename();
  return name != nullptr ? std::string(name) : std::string("unknown");
}
int BlasNumThreads() { return openblas_get_num_threads(); }
void SetBlasNumThreads(int num_threads) { openblas_set_num_threads(num_threads); }

}  // namespace relight::engine
