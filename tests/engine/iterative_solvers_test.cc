// The benchmark's baselines must be correct for its ratios to mean anything:
// each iterative solver reaches the direct solution to its tolerance.
#include "tests/support/iterative_solvers.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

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
    // Every sweep or matrix-vector product reads the matrix once.
    EXPECT_GE(r.matrix_passes, r.iterations) << name;
    EXPECT_LE(r.matrix_passes, r.iterations + 3) << name;
    double d2 = 0, w2 = 0;
    for (std::size_t i = 0; i < b.size(); ++i) {
      d2 += (b[i] - w[i]) * (b[i] - w[i]);
      w2 += w[i] * w[i];
    }
    EXPECT_LT(std::sqrt(d2 / w2), 1e-7) << name;
  }
}

struct Channel {
  std::vector<double> e, want;
};

// Channel c of a random emission and its direct (double factor) solution.
Channel DirectChannel(const SyntheticSystem& sys, int c, uint64_t seed) {
  auto direct = engine::RadiositySystem::Build(sys.input(), {.scalar = engine::Scalar::kDouble});
  EXPECT_TRUE(direct.ok());
  const std::vector<float> ef = RandomEmission(sys.n(), 0.2, seed);
  std::vector<double> all(ef.begin(), ef.end()), want(all.size());
  EXPECT_TRUE(direct->Solve(all, want).ok());
  Channel ch;
  for (int i = 0; i < sys.n(); ++i) {
    ch.e.push_back(all[static_cast<std::size_t>(i) * 3 + static_cast<std::size_t>(c)]);
    ch.want.push_back(want[static_cast<std::size_t>(i) * 3 + static_cast<std::size_t>(c)]);
  }
  return ch;
}

double RelativeError(const std::vector<double>& b, const std::vector<double>& want) {
  double d2 = 0, w2 = 0;
  for (std::size_t i = 0; i < b.size(); ++i) {
    d2 += (b[i] - want[i]) * (b[i] - want[i]);
    w2 += want[i] * want[i];
  }
  return std::sqrt(d2 / w2);
}

// sum_j A_j (1 - rho_j) (B_j - E_j) / rho_j: what the patches absorbed of
// the light they received, from an estimate B of progressive refinement.
double AbsorbedFromRadiosity(const ShootingChannel<double>& ch, const std::vector<double>& e,
                             const std::vector<double>& b) {
  double s = 0;
  for (std::size_t j = 0; j < b.size(); ++j) {
    s += ch.area_m2[j] * (1 - ch.rho[j]) * (b[j] - e[j]) / ch.rho[j];
  }
  return s;
}

void ExpectEnergyBalance(const ShootingEnergy& en, const std::string& what) {
  EXPECT_NEAR(en.absorbed + en.unshot + en.escaped, en.emitted, 1e-10 * en.emitted) << what;
}

TEST(IterativeSolversTest, ShootingConvergesToTheDirectSolution) {
  // Closed and open rooms, with black patches (rho = 0) in the second.
  SyntheticOptions closed;
  closed.num_patches = 400;
  closed.rho_min = 0.3;
  closed.rho_max = 0.9;
  SyntheticOptions leaky = closed;
  leaky.closure_min = 0.7;
  leaky.zero_rho_fraction = 0.1;
  leaky.seed = 5;
  for (const SyntheticOptions& o : {closed, leaky}) {
    const SyntheticSystem sys = MakeSyntheticSystem(o);
    const int c = 2;
    const Channel want = DirectChannel(sys, c, 3);
    for (ShootingKind kind : {ShootingKind::kSouthwell, ShootingKind::kProgressiveRefinement}) {
      const std::string name = std::string(kind == ShootingKind::kSouthwell ? "southwell" : "pr") +
                               (o.closure_min < 1 ? " open" : " closed");
      const ShootingChannel<double> ch = MakeShootingChannel<double>(sys.input(), c, kind);
      std::vector<double> b(want.e.size());
      const ShootingResult<double> r =
          SolveShooting<double>(ch, want.e, b, {.tol = 1e-9, .absorbed_targets = {0.95, 0.99}});
      EXPECT_TRUE(r.result.converged) << name;
      EXPECT_LE(r.result.relative_residual, 1e-9) << name;
      EXPECT_GT(r.result.iterations, o.num_patches) << name;
      EXPECT_LT(RelativeError(b, want.want), 1e-7) << name;
      EXPECT_NEAR(r.result.matrix_passes, double(r.result.iterations) / o.num_patches, 3) << name;
      // The ambient term vanishes with the unshot light.
      EXPECT_LT(RelativeError(r.b_ambient, want.want), 1e-7) << name;
      ExpectEnergyBalance(r.energy, name);
      if (o.closure_min == 1) {
        // Everything emitted in a closed room is absorbed in the end.
        EXPECT_NEAR(r.energy.absorbed_fraction(), 1, 1e-8) << name;
        EXPECT_NEAR(r.energy.escaped, 0, 1e-6 * r.energy.emitted) << name;
        ASSERT_EQ(r.snapshots.size(), 2u);
        const ShootingSnapshot<double>& s95 = r.snapshots[0];
        const ShootingSnapshot<double>& s99 = r.snapshots[1];
        ASSERT_TRUE(s95.reached && s99.reached) << name;
        EXPECT_LT(s95.steps, s99.steps) << name;
        EXPECT_LE(s95.seconds, s99.seconds) << name;
        EXPECT_LT(s99.steps, r.result.iterations) << name;
        EXPECT_GE(s95.energy.absorbed_fraction(), 0.95) << name;
        EXPECT_LT(s95.energy.absorbed_fraction(), 0.99) << name;
        EXPECT_GE(s99.energy.absorbed_fraction(), 0.99) << name;
        ExpectEnergyBalance(s95.energy, name + " at 95%");
        ExpectEnergyBalance(s99.energy, name + " at 99%");
        EXPECT_GT(RelativeError(s95.b, want.want), RelativeError(s99.b, want.want)) << name;
        if (kind == ShootingKind::kProgressiveRefinement) {
          // The absorbed measure is the one the radiosity estimate implies.
          EXPECT_NEAR(AbsorbedFromRadiosity(ch, want.e, s95.b), s95.energy.absorbed,
                      1e-9 * r.energy.emitted);
          EXPECT_NEAR(AbsorbedFromRadiosity(ch, want.e, s99.b), s99.energy.absorbed,
                      1e-9 * r.energy.emitted);
        }
      } else {
        EXPECT_GT(r.energy.escaped, 0.01 * r.energy.emitted) << name;
        EXPECT_LT(r.energy.absorbed_fraction(), 0.99) << name;
      }
    }
  }
}

// Two facing unit patches (F_12 = F_21 = 1), rho 0.5 and 0.8, patch 1 emits
// 1 W/m^2. Shot k leaves the unshot power u_k: 0.8, 0.4, 0.32, 0.16, 0.128,
// 0.064, 0.0512, 0.0256 (patch 1 again after the 8th), 0.02048, 0.01024,
// 0.008192, and absorbed = 1 - u_k (closed). So 95% is first reached after
// shot 8 (0.9744) and 99% after shot 11 (0.991808). Exact answer: B_1 =
// 1 / (1 - 0.4), B_2 = 0.8 B_1.
TEST(IterativeSolversTest, TwoPatchAbsorbedFractionsByHand) {
  const std::vector<double> area = {1.0, 1.0};
  const std::vector<engine::Rgb> rho = {{0.5f, 0.5f, 0.5f}, {0.8f, 0.8f, 0.8f}};
  engine::SymmetricCoupling g(2);
  g.row(0)[0] = 0.0f;
  g.row(1)[0] = 1.0f;
  g.row(1)[1] = 0.0f;
  const engine::RadiosityInput input{area, rho, &g};
  const std::vector<double> e = {1.0, 0.0};
  for (ShootingKind kind : {ShootingKind::kSouthwell, ShootingKind::kProgressiveRefinement}) {
    const ShootingChannel<double> ch = MakeShootingChannel<double>(input, 0, kind);
    EXPECT_NEAR(ch.absorb[0], 0.2, 1e-7);
    EXPECT_NEAR(ch.absorb[1], 0.5, 1e-7);
    EXPECT_NEAR(ch.rho_avg, 0.65, 1e-7);
    std::vector<double> b(2);
    const ShootingResult<double> r =
        SolveShooting<double>(ch, e, b, {.tol = 1e-12, .absorbed_targets = {0.95, 0.99}});
    ASSERT_TRUE(r.result.converged);
    const double rho2 = 0.8f;  // as stored
    EXPECT_NEAR(b[0], 1 / (1 - 0.5 * rho2), 1e-11);
    EXPECT_NEAR(b[1], rho2 / (1 - 0.5 * rho2), 1e-11);
    ASSERT_EQ(r.snapshots.size(), 2u);
    const ShootingSnapshot<double>& s95 = r.snapshots[0];
    const ShootingSnapshot<double>& s99 = r.snapshots[1];
    EXPECT_EQ(s95.steps, 8);
    EXPECT_EQ(s99.steps, 11);
    EXPECT_NEAR(s95.energy.absorbed_fraction(), 0.9744, 1e-7);
    EXPECT_NEAR(s95.energy.unshot, 0.0256, 1e-7);
    EXPECT_NEAR(s99.energy.absorbed_fraction(), 0.991808, 1e-7);
    EXPECT_NEAR(s99.energy.unshot, 0.008192, 1e-7);
    // Relaxed so far: patch 1 1 + 0.4 + 0.16 + 0.064, patch 2 0.8 + 0.32 +
    // 0.128 + 0.0512; the 0.0256 W unshot sits on patch 1.
    EXPECT_NEAR(s95.b[1], 1.2992, 1e-7);
    if (kind == ShootingKind::kProgressiveRefinement) {
      EXPECT_NEAR(s95.b[0], 1.624 + 0.0256, 1e-7);  // shows what it received
      EXPECT_NEAR(AbsorbedFromRadiosity(ch, e, s95.b), 0.9744, 1e-7);
      // Ambient: 0.0256 W over 2 m^2, times 1 / (1 - 0.65).
      const double ambient = 0.0256 / 2 / 0.35;
      EXPECT_NEAR(s95.b_ambient[0], s95.b[0] + 0.5 * ambient, 1e-7);
      EXPECT_NEAR(s95.b_ambient[1], s95.b[1] + 0.8 * ambient, 1e-7);
    } else {
      EXPECT_NEAR(s95.b[0], 1.624, 1e-7);  // Southwell shows only what was relaxed
    }
  }
}

}  // namespace
}  // namespace relight::testing
