// The benchmark's baselines must be correct for its ratios to mean anything:
// each iterative solver reaches the direct solution to its tolerance.
#include "tests/support/iterative_solvers.h"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/support/synthetic_system.h"

namespace relight::testing {
namespace {

TEST(IterativeSolversTest, AllConvergeToTheDirectSolution) {
  SyntheticOptions o;
  o.num_patches = 400;
  o.rho_min = 0.3;
  o.rho_max = 0.9;
  const SyntheticSystem sys = MakeSyntheticSystem(o);
  auto direct = engine::RadiositySystem::Build(sys.input(), {.scalar = engine::Scalar::kDouble});
  ASSERT_TRUE(direct.ok());
  const std::vector<float> ef = RandomEmission(o.num_patches, 0.2, 3);
  std::vector<double> all(ef.begin(), ef.end()), want(all.size());
  ASSERT_TRUE(direct->Solve(all, want).ok());
  const int c = 1;
  const DenseChannel<double> dense = MakeDenseChannel<double>(sys.input(), c);
  std::vector<double> e(static_cast<std::size_t>(o.num_patches)), w(e.size());
  for (std::size_t i = 0; i < e.size(); ++i) {
    e[i] = all[i * 3 + c];
    w[i] = want[i * 3 + c];
  }
  using Solver = IterativeResult (*)(const DenseChannel<double>&, std::span<const double>,
                                     std::span<double>, double, int);
  const std::pair<const char*, Solver> solvers[] = {{"jacobi", SolveJacobi<double>},
                                                    {"gauss-seidel", SolveGaussSeidel<double>},
                                                    {"pcg", SolvePcg<double>}};
  for (const auto& [name, solve] : solvers) {
    std::vector<double> b(e.size());
    const IterativeResult r = solve(dense, e, b, 1e-9, 5000);
    EXPECT_TRUE(r.converged) << name;
    EXPECT_LE(r.relative_residual, 1e-9) << name;
    EXPECT_GT(r.iterations, 1) << name;
    double d2 = 0, w2 = 0;
    for (std::size_t i = 0; i < b.size(); ++i) {
      d2 += (b[i] - w[i]) * (b[i] - w[i]);
      w2 += w[i] * w[i];
    }
    EXPECT_LT(std::sqrt(d2 / w2), 1e-7) << name;
  }
}

}  // namespace
}  // namespace relight::testing
