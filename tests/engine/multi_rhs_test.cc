// The few-right-hand-side kernels against plain loops (every remainder path:
// rows not a multiple of 16 or 8, columns not a multiple of 8 or 4, 1..9
// right-hand sides), and RfpCholesky's use of them above
// kMinMultiRhsOrder against its single-column BLAS path.
#include "server/engine/multi_rhs.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <thread>
#include <vector>

#include "server/engine/huge_buffer.h"
#include "server/engine/rfp_cholesky.h"

namespace relight::engine {
namespace {

std::vector<float> Random(std::size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}

TEST(MultiRhsTest, UpdateMatchesPlainLoops) {
  if (!HasMultiRhsKernels()) GTEST_SKIP() << "no AVX2/FMA";
  for (char trans : {'N', 'T'}) {
    for (int rows : {1, 15, 16, 37, 130}) {
      for (int cols : {1, 7, 13, 64}) {
        for (int nrhs = 1; nrhs <= 9; ++nrhs) {
          const int ld = rows + 3, xrows = trans == 'N' ? cols : rows,
                    yrows = trans == 'N' ? rows : cols;
          const int ldx = std::max(xrows, yrows) + 1;
          const std::vector<float> m = Random(static_cast<std::size_t>(ld) * cols, 1);
          const std::vector<float> x = Random(static_cast<std::size_t>(ldx) * nrhs, 2);
          std::vector<float> y = Random(static_cast<std::size_t>(ldx) * nrhs, 3), want = y;
          for (int r = 0; r < nrhs; ++r) {
            for (int i = 0; i < yrows; ++i) {
              double s = want[static_cast<std::size_t>(i + r * ldx)];
              for (int k = 0; k < xrows; ++k) {
                const float mik = trans == 'N' ? m[static_cast<std::size_t>(i + k * ld)]
                                               : m[static_cast<std::size_t>(k + i * ld)];
                s -= double(mik) * x[static_cast<std::size_t>(k + r * ldx)];
              }
              want[static_cast<std::size_t>(i + r * ldx)] = static_cast<float>(s);
            }
          }
          MultiRhsUpdate(trans, rows, cols, m.data(), ld, x.data(), y.data(), nrhs, ldx);
          for (std::size_t v = 0; v < y.size(); ++v) {
            ASSERT_NEAR(y[v], want[v], 1e-4)
                << trans << " rows " << rows << " cols " << cols << " nrhs " << nrhs;
          }
        }
      }
    }
  }
}

TEST(MultiRhsTest, TriangularLeafSolvesEveryForm) {
  if (!HasMultiRhsKernels()) GTEST_SKIP() << "no AVX2/FMA";
  const int n = 45, ld = 50, nrhs = 3;
  std::vector<float> a = Random(static_cast<std::size_t>(ld) * n, 4);
  for (int i = 0; i < n; ++i)
    a[static_cast<std::size_t>(i + i * ld)] = 4 + float(i % 3);  // well conditioned
  for (char uplo : {'L', 'U'}) {
    for (char trans : {'N', 'T'}) {
      // op(A)(i, k) from the stored triangle only.
      auto op = [&](int i, int k) -> double {
        const int r = trans == 'N' ? i : k, c = trans == 'N' ? k : i;
        const bool stored = uplo == 'L' ? r >= c : r <= c;
        return stored ? a[static_cast<std::size_t>(r + c * ld)] : 0.0;
      };
      const std::vector<float> want = Random(static_cast<std::size_t>(n) * nrhs, 5);
      std::vector<float> x(want.size());
      for (int r = 0; r < nrhs; ++r) {
        for (int i = 0; i < n; ++i) {
          double s = 0;
          for (int k = 0; k < n; ++k) s += op(i, k) * want[static_cast<std::size_t>(k + r * n)];
          x[static_cast<std::size_t>(i + r * n)] = static_cast<float>(s);
        }
      }
      MultiRhsTriangularLeaf(uplo, trans, n, a.data(), ld, x.data(), nrhs, n);
      for (std::size_t v = 0; v < x.size(); ++v) ASSERT_NEAR(x[v], want[v], 1e-4) << uplo << trans;
    }
  }
}

// A factored, diagonally dominant pseudo-random matrix of order n (a hash
// fills the packed array: a generator per element costs seconds under the
// sanitizers at these orders).
RfpCholesky<float> RandomFactor(int n, uint32_t seed) {
  HugeBuffer<float> data(RfpCholesky<float>::PackedSize(n));
  for (std::size_t v = 0; v < data.size(); ++v) {
    const uint32_t h = (static_cast<uint32_t>(v) ^ seed) * 2654435761u;
    data.data()[v] = static_cast<float>(h >> 8) / 16777216.0f;
  }
  auto m = RfpCholesky<float>::FromRfpArray(n, false, std::move(data));
  EXPECT_TRUE(m.ok());
  for (int i = 0; i < n; ++i) m->Set(i, i, 2.0f * float(n));
  EXPECT_TRUE(m->Factorize().ok());
  return std::move(*m);
}

TEST(MultiRhsTest, RfpSolveAboveTheThresholdMatchesSingleColumns) {
  const int n = RfpCholesky<float>::kMinMultiRhsOrder + 1;
  const RfpCholesky<float> m = RandomFactor(n, 6);
  ASSERT_TRUE(m.factored());
  for (int nrhs : {1, 2, 7}) {
    for (int threads : {0, 1}) {
      if (nrhs == 1 && threads == 0) continue;  // the ?gemv path itself
      EXPECT_EQ(m.UsesMultiRhsKernels(nrhs), nrhs > 1 && HasMultiRhsKernels());
      EXPECT_EQ(m.UsesMultiRhsKernels(nrhs, threads),
                (nrhs > 1 || threads == 1) && HasMultiRhsKernels());
      const std::vector<float> b = Random(static_cast<std::size_t>(n) * nrhs, 7);
      std::vector<float> many = b, single = b;
      m.SolveMany(many.data(), nrhs, n, threads);
      for (int c = 0; c < nrhs; ++c) m.Solve(single.data() + static_cast<std::size_t>(c) * n);
      double err = 0, scale = 0;
      for (std::size_t v = 0; v < b.size(); ++v) {
        err = std::max(err, double(std::abs(many[v] - single[v])));
        scale = std::max(scale, double(std::abs(single[v])));
      }
      EXPECT_LT(err / scale, 1e-5) << "nrhs " << nrhs << " threads " << threads;
    }
  }
}

// SolveTogether (one dense request: a column on each channel factor, every
// core on all of them) computes exactly what each factor's own solve on one
// thread does, for factors of odd and even order and several column counts,
// whether the helper threads join in or are busy with another caller's
// solve (three callers at once: some run theirs alone).
TEST(MultiRhsTest, SolveTogetherEqualsEachFactorAloneBitForBit) {
  if (!HasMultiRhsKernels()) GTEST_SKIP() << "no AVX2/FMA";
  const int n1 = RfpCholesky<float>::kMinMultiRhsOrder + 1;
  const int n2 = RfpCholesky<float>::kMinMultiRhsOrder + 40;
  const RfpCholesky<float> f1 = RandomFactor(n1, 8), f2 = RandomFactor(n2, 9);
  struct Part {
    const RfpCholesky<float>* factor;
    int nrhs;
  };
  const Part layout[] = {{&f1, 1}, {&f2, 1}, {&f1, 3}};
  std::vector<std::vector<float>> b, want;
  for (const Part& p : layout) {
    b.push_back(Random(static_cast<std::size_t>(p.factor->n()) * p.nrhs,
                       static_cast<uint32_t>(b.size() + 10)));
    want.push_back(b.back());
    p.factor->SolveMany(want.back().data(), p.nrhs, p.factor->n(), /*threads=*/1);
  }
  auto solve = [&](int threads) {
    std::vector<std::vector<float>> x = b;
    std::vector<RfpCholesky<float>::Columns> parts;
    for (std::size_t k = 0; k < x.size(); ++k) {
      parts.push_back({layout[k].factor, x[k].data(), layout[k].nrhs, layout[k].factor->n()});
    }
    RfpCholesky<float>::SolveTogether(parts.data(), static_cast<int>(parts.size()), threads);
    return x;
  };
  for (int threads : {0, 1}) EXPECT_EQ(solve(threads), want) << "threads " << threads;
  std::vector<std::vector<std::vector<float>>> got(3);
  std::vector<std::thread> callers;
  for (auto& g : got) callers.emplace_back([&] { g = solve(0); });
  for (auto& t : callers) t.join();
  for (const auto& g : got) EXPECT_EQ(g, want) << "concurrent callers";
}

}  // namespace
}  // namespace relight::engine
