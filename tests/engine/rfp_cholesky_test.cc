#include "server/engine/rfp_cholesky.h"

#include <gtest/gtest.h>
#include <lapacke.h>

#include <Eigen/Dense>
#include <random>
#include <set>

namespace relight::engine {
namespace {

// A well-conditioned random SPD matrix: I + (small symmetric noise).
Eigen::MatrixXd RandomSpd(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::MatrixXd a(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) a(i, j) = a(j, i) = (i == j) ? 1.0 : 0.9 * u(rng) / n;
  return a;
}

template <typename T>
RfpCholesky<T> FromDense(const Eigen::MatrixXd& a) {
  const int n = static_cast<int>(a.rows());
  RfpCholesky<T> m(n);
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) m.Set(i, j, static_cast<T>(a(i, j)));
  return m;
}

class RfpLayoutTest : public ::testing::TestWithParam<int> {};

TEST_P(RfpLayoutTest, IndexCoversArrayExactlyOnce) {
  const int n = GetParam();
  RfpCholesky<float> m(n);
  std::set<std::size_t> seen;
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) {
      const std::size_t k = m.Index(i, j);
      ASSERT_LT(k, RfpCholesky<float>::PackedSize(n)) << "(" << i << "," << j << ")";
      ASSERT_TRUE(seen.insert(k).second) << "(" << i << "," << j << ") collides";
    }
  EXPECT_EQ(seen.size(), RfpCholesky<float>::PackedSize(n));
  EXPECT_EQ(m.size_bytes(), RfpCholesky<float>::PackedSize(n) * sizeof(float));
}

// Our index map must be LAPACK's: ?tfttr unpacks our array into the dense
// triangle we wrote.
TEST_P(RfpLayoutTest, LayoutIsLapackRfp) {
  const int n = GetParam();
  if (n == 0) GTEST_SKIP();
  RfpCholesky<double> m(n);
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) m.Set(i, j, 1000.0 * i + j);
  std::vector<double> dense(static_cast<std::size_t>(n) * n, -1.0);
  ASSERT_EQ(LAPACKE_dtfttr_work(LAPACK_COL_MAJOR, 'N', 'L', n, m.data().data(), dense.data(), n),
            0);
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i)
      ASSERT_EQ(dense[static_cast<std::size_t>(i) + static_cast<std::size_t>(j) * n],
                1000.0 * i + j);
}

INSTANTIATE_TEST_SUITE_P(Orders, RfpLayoutTest, ::testing::Values(0, 1, 2, 3, 4, 7, 10, 101));

class RfpFactorTest : public ::testing::TestWithParam<int> {};

// The half-storage factor equals LAPACK's full-storage ?potrf factor.
TEST_P(RfpFactorTest, FactorEqualsFullStoragePotrf) {
  const int n = GetParam();
  const Eigen::MatrixXd a = RandomSpd(n, 7 + static_cast<uint64_t>(n));
  RfpCholesky<double> m = FromDense<double>(a);
  ASSERT_TRUE(m.Factorize().ok());
  EXPECT_TRUE(m.factored());
  Eigen::MatrixXd full = a;
  ASSERT_EQ(LAPACKE_dpotrf_work(LAPACK_COL_MAJOR, 'L', n, full.data(), n), 0);
  double max_err = 0;
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) max_err = std::max(max_err, std::abs(m.Get(i, j) - full(i, j)));
  EXPECT_LT(max_err, 1e-13);
}

TEST_P(RfpFactorTest, SolveMatchesDenseForOneAndManyRhs) {
  const int n = GetParam();
  const Eigen::MatrixXd a = RandomSpd(n, 11 + static_cast<uint64_t>(n));
  RfpCholesky<double> md = FromDense<double>(a);
  RfpCholesky<float> mf = FromDense<float>(a);
  ASSERT_TRUE(md.Factorize().ok());
  ASSERT_TRUE(mf.Factorize().ok());
  // The dense oracle's factor once (unoptimized Eigen under the sanitizer
  // build takes minutes per factorization at n = 2100).
  const Eigen::LLT<Eigen::MatrixXd> oracle(a);
  // 2..32 columns take the few-right-hand-side kernels in float (split over
  // the cores, remainders of 16 rows / 4 columns / 4 and 2 right-hand sides);
  // 33 the padded BLAS path.
  for (int nrhs : {1, 2, 3, 5, 8, 17, 33}) {
    Eigen::MatrixXd b = Eigen::MatrixXd::Random(n, nrhs);
    Eigen::MatrixXd want = oracle.solve(b);
    Eigen::MatrixXd xd = b;
    md.SolveMany(xd.data(), nrhs, n);
    Eigen::MatrixXf xf = b.cast<float>();
    mf.SolveMany(xf.data(), nrhs, n);
    EXPECT_LT((xd - want).norm() / want.norm(), 1e-13) << "nrhs " << nrhs;
    EXPECT_LT((xf.cast<double>() - want).norm() / want.norm(), 1e-5) << "nrhs " << nrhs;
    // On the calling thread only (as RadiositySystem runs factors side by
    // side), including one column through the kernels.
    Eigen::MatrixXf x1 = b.cast<float>();
    mf.SolveMany(x1.data(), nrhs, n, /*threads=*/1);
    EXPECT_LT((x1.cast<double>() - want).norm() / want.norm(), 1e-5)
        << "nrhs " << nrhs << ", 1 thread";
  }
}

// Orders around the recursion thresholds (leaf 256 for solves, 512 for
// factorization, panel 1024), even and odd.
INSTANTIATE_TEST_SUITE_P(Orders, RfpFactorTest,
                         ::testing::Values(1, 2, 3, 64, 255, 513, 1100, 1301, 2100));

TEST(RfpCholeskyTest, IndefiniteMatrixFailsAndNamesRow) {
  Eigen::MatrixXd a = RandomSpd(700, 3);
  a(600, 600) = -1.0;
  RfpCholesky<double> m = FromDense<double>(a);
  int failed_row = -1;
  const Status s = m.Factorize({}, &failed_row);
  EXPECT_EQ(s.code(), StatusCode::kFailedPrecondition) << s.ToString();
  EXPECT_NE(s.message().find("601"), std::string::npos) << s.message();
  EXPECT_EQ(failed_row, 600);
  EXPECT_FALSE(m.factored());
}

TEST(RfpCholeskyTest, NanInputNeverYieldsAFactor) {
  Eigen::MatrixXd a = RandomSpd(50, 4);
  RfpCholesky<double> m = FromDense<double>(a);
  m.Set(40, 3, std::numeric_limits<double>::quiet_NaN());
  EXPECT_FALSE(m.Factorize().ok());
  EXPECT_FALSE(m.factored());
}

TEST(RfpCholeskyTest, ProgressIsMonotoneAndEndsAtOne) {
  RfpCholesky<float> m = FromDense<float>(RandomSpd(2500, 5));
  std::vector<double> seen;
  JobHooks hooks;
  hooks.progress = [&](double f) { seen.push_back(f); };
  ASSERT_TRUE(m.Factorize(hooks).ok());
  ASSERT_GT(seen.size(), 5u);
  for (std::size_t i = 1; i < seen.size(); ++i) EXPECT_GE(seen[i], seen[i - 1]);
  EXPECT_DOUBLE_EQ(seen.back(), 1.0);
  // The flop accounting is complete: the last block lands at ~100%.
  EXPECT_GT(seen[seen.size() - 2], 0.95);
}

TEST(RfpCholeskyTest, CancelStopsFactorization) {
  RfpCholesky<float> m = FromDense<float>(RandomSpd(2500, 6));
  CancellationToken token;
  JobHooks hooks;
  hooks.cancel = &token;
  double last = 0;
  hooks.progress = [&](double f) {
    last = f;
    if (f > 0.3) token.Cancel();
  };
  const Status s = m.Factorize(hooks);
  EXPECT_EQ(s.code(), StatusCode::kCancelled);
  EXPECT_FALSE(m.factored());
  EXPECT_LT(last, 0.9);
}

TEST(RfpCholeskyTest, FromRfpArrayChecksSize) {
  auto bad = RfpCholesky<float>::FromRfpArray(10, true, HugeBuffer<float>(54));
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  auto good = RfpCholesky<float>::FromRfpArray(10, true, HugeBuffer<float>(55));
  ASSERT_TRUE(good.ok());
  EXPECT_TRUE(good->factored());
}

TEST(RfpCholeskyTest, RefactoringIsRejected) {
  RfpCholesky<double> m = FromDense<double>(RandomSpd(10, 8));
  ASSERT_TRUE(m.Factorize().ok());
  EXPECT_EQ(m.Factorize().code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace relight::engine
