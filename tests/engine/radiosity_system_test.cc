#include "server/engine/radiosity_system.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <span>
#include <tuple>

#include "server/engine/rfp_cholesky.h"
#include "tests/support/compare.h"
#include "tests/support/synthetic_system.h"

namespace relight::engine {
namespace {

using testing::MakeSyntheticSystem;
using testing::RandomEmission;
using testing::RelativeError;
using testing::SyntheticOptions;
using testing::SyntheticSystem;

// Dense LU of the original system (I - rho F) B = E, per channel, in double.
std::vector<double> DenseLuSolve(const RadiosityInput& in, const std::vector<float>& e) {
  const int n = in.coupling->n();
  std::vector<double> b(e.size());
  for (int c = 0; c < kNumChannels; ++c) {
    Eigen::MatrixXd m(n, n);
    Eigen::VectorXd rhs(n);
    for (int i = 0; i < n; ++i) {
      const double rho = in.reflectance[static_cast<std::size_t>(i)][static_cast<std::size_t>(c)];
      for (int j = 0; j < n; ++j) {
        m(i, j) = (i == j ? 1.0 : 0.0) -
                  rho * in.coupling->get(i, j) / in.area_m2[static_cast<std::size_t>(i)];
      }
      rhs(i) = e[static_cast<std::size_t>(i) * 3 + static_cast<std::size_t>(c)];
    }
    const Eigen::VectorXd x = m.partialPivLu().solve(rhs);
    for (int i = 0; i < n; ++i)
      b[static_cast<std::size_t>(i) * 3 + static_cast<std::size_t>(c)] = x(i);
  }
  return b;
}

// Random physically valid systems: rho in [0, 0.99), F >= 0, row sums <= 1
// (open by up to 50%, never over, so assembly must not rescale anything).
SyntheticOptions RandomOptions(int n, uint64_t seed) {
  SyntheticOptions o;
  o.num_patches = n;
  o.rho_min = 0.0;
  o.rho_max = 0.99;
  o.closure_min = 0.5;
  o.closure_max = 0.999;
  o.zero_rho_fraction = 0.05;
  o.seed = seed;
  return o;
}

class DenseAgreementTest : public ::testing::TestWithParam<int> {};

TEST_P(DenseAgreementTest, FloatFactorMatchesDenseLu) {
  const int n = GetParam();
  const SyntheticSystem sys = MakeSyntheticSystem(RandomOptions(n, 100 + static_cast<uint64_t>(n)));
  auto solver = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(solver.ok()) << solver.status().ToString();
  EXPECT_EQ(solver->report().rows_rescaled, 0) << solver->report().ToString();
  if (n > 10) {
    EXPECT_EQ(solver->report().num_factors, 3);
  }
  const std::vector<float> e = RandomEmission(n, 0.2, 5);
  std::vector<float> b(e.size());
  ASSERT_TRUE(solver->Solve(e, b).ok());
  EXPECT_LT(RelativeError(b, DenseLuSolve(sys.input(), e)), 1e-5);
}

TEST_P(DenseAgreementTest, DoubleFactorMatchesDenseLu) {
  const int n = GetParam();
  const SyntheticSystem sys = MakeSyntheticSystem(RandomOptions(n, 200 + static_cast<uint64_t>(n)));
  auto solver = RadiositySystem::Build(sys.input(), {.scalar = Scalar::kDouble});
  ASSERT_TRUE(solver.ok()) << solver.status().ToString();
  EXPECT_EQ(solver->report().rows_rescaled, 0);
  const std::vector<float> ef = RandomEmission(n, 0.2, 6);
  const std::vector<double> e(ef.begin(), ef.end());
  std::vector<double> b(e.size());
  ASSERT_TRUE(solver->Solve(e, b).ok());
  EXPECT_LT(RelativeError(b, DenseLuSolve(sys.input(), ef)), 1e-10);
}

INSTANTIATE_TEST_SUITE_P(Sizes, DenseAgreementTest, ::testing::Values(1, 2, 57, 300, 1000));

TEST(RadiositySystemTest, FurnaceClosedUniform) {
  SyntheticOptions o;
  o.num_patches = 800;
  o.rho_min = o.rho_max = 0.5;
  o.distinct_channels = false;
  const SyntheticSystem sys = MakeSyntheticSystem(o);
  auto solver = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(solver.ok()) << solver.status().ToString();
  EXPECT_EQ(solver->report().num_factors, 1);
  std::vector<float> e(static_cast<std::size_t>(o.num_patches) * 3, 1.0f), b(e.size());
  ASSERT_TRUE(solver->Solve(e, b).ok());
  for (std::size_t v = 0; v < b.size(); ++v) ASSERT_NEAR(b[v], 2.0, 2.0 * 1e-5) << "value " << v;
}

TEST(RadiositySystemTest, FactorsAtRho0999WithClosedRows) {
  SyntheticOptions o;
  o.num_patches = 600;
  o.rho_min = o.rho_max = 0.999;
  o.distinct_channels = false;
  const SyntheticSystem sys = MakeSyntheticSystem(o);
  for (Scalar s : {Scalar::kFloat, Scalar::kDouble}) {
    auto solver = RadiositySystem::Build(sys.input(), {.scalar = s});
    ASSERT_TRUE(solver.ok()) << ScalarName(s) << ": " << solver.status().ToString();
    // Furnace at kappa ~ 2000: B = E / (1 - rho) = 1000 E. G is stored in
    // float, so rows close only to ~1e-8, which 1 / (1 - rho) amplifies to
    // ~1e-5 in B even for a double factor; float adds kappa * 6e-8.
    std::vector<float> e(static_cast<std::size_t>(o.num_patches) * 3, 1.0f), b(e.size());
    ASSERT_TRUE(solver->Solve(e, b).ok());
    for (float v : b)
      ASSERT_NEAR(v, 1000.0, 1000.0 * (s == Scalar::kFloat ? 1e-3 : 1e-4))
          << solver->report().ToString();
  }
}

TEST(RadiositySystemTest, BlackPatchesAreExactAndStillEmit) {
  SyntheticOptions o = RandomOptions(400, 9);
  o.zero_rho_fraction = 0.25;
  SyntheticSystem sys = MakeSyntheticSystem(o);
  sys.reflectance[3] = {0.5f, 0.0f, 0.2f};  // black in one channel only
  auto solver = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(solver.ok()) << solver.status().ToString();
  std::vector<float> e(static_cast<std::size_t>(o.num_patches) * 3, 0.0f), b(e.size());
  int lit = -1;
  for (int i = 0; i < o.num_patches; ++i) {
    if (sys.reflectance[static_cast<std::size_t>(i)] == Rgb{0, 0, 0}) {
      lit = i;
      break;
    }
  }
  ASSERT_GE(lit, 0);
  for (int c = 0; c < 3; ++c)
    e[static_cast<std::size_t>(lit) * 3 + static_cast<std::size_t>(c)] = 7.25f;
  e[3 * 3 + 1] = 1.5f;
  ASSERT_TRUE(solver->Solve(e, b).ok());
  for (int i = 0; i < o.num_patches; ++i)
    for (int c = 0; c < 3; ++c) {
      const std::size_t v = static_cast<std::size_t>(i) * 3 + static_cast<std::size_t>(c);
      if (sys.reflectance[static_cast<std::size_t>(i)][static_cast<std::size_t>(c)] == 0.0f) {
        ASSERT_EQ(b[v], e[v]) << "patch " << i << " channel " << c;  // bit-exact
      }
    }
  EXPECT_LT(RelativeError(b, DenseLuSolve(sys.input(), e)), 1e-5);
  // The black emitter lights its neighbours.
  double others = 0;
  for (int i = 0; i < o.num_patches; ++i)
    if (i != lit) others += b[static_cast<std::size_t>(i) * 3];
  EXPECT_GT(others, 0.0);
}

TEST(RadiositySystemTest, AllBlackSceneReturnsEmission) {
  SyntheticOptions o = RandomOptions(20, 1);
  o.zero_rho_fraction = 1.0;
  const SyntheticSystem sys = MakeSyntheticSystem(o);
  auto solver = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(solver.ok());
  const std::vector<float> e = RandomEmission(20, 0.5, 2);
  std::vector<float> b(e.size());
  ASSERT_TRUE(solver->Solve(e, b).ok());
  EXPECT_EQ(b, e);
}

TEST(RadiositySystemTest, IdenticalChannelsShareAFactor) {
  SyntheticSystem sys = MakeSyntheticSystem(RandomOptions(100, 3));
  for (Rgb& rho : sys.reflectance) rho[2] = rho[0];
  auto solver = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(solver.ok());
  const AssemblyReport& r = solver->report();
  EXPECT_EQ(r.num_factors, 2);
  EXPECT_EQ(r.channel_factor[0], r.channel_factor[2]);
  EXPECT_NE(r.channel_factor[0], r.channel_factor[1]);
  const std::vector<float> e = RandomEmission(100, 0.3, 4);
  std::vector<float> b(e.size());
  ASSERT_TRUE(solver->Solve(e, b).ok());
  EXPECT_LT(RelativeError(b, DenseLuSolve(sys.input(), e)), 1e-5);
}

// SolveBatch of `count` random emissions against one Solve each: every
// emission's radiosity within `tolerance` (relative).
void ExpectBatchEqualsSingleSolves(const RadiositySystem& solver, int n, int count, uint64_t seed,
                                   double tolerance) {
  std::vector<float> all, single_b;
  for (int k = 0; k < count; ++k) {
    const std::vector<float> e = RandomEmission(n, 0.05 + 0.1 * k, seed + static_cast<uint64_t>(k));
    all.insert(all.end(), e.begin(), e.end());
    std::vector<float> b(e.size());
    ASSERT_TRUE(solver.Solve(e, b).ok());
    single_b.insert(single_b.end(), b.begin(), b.end());
  }
  std::vector<float> batch_b(all.size());
  ASSERT_TRUE(solver.SolveBatch(count, all, batch_b).ok());
  const std::size_t stride = static_cast<std::size_t>(n) * 3;
  for (int k = 0; k < count; ++k) {
    std::vector<float> got(batch_b.begin() + static_cast<std::ptrdiff_t>(k * stride),
                           batch_b.begin() + static_cast<std::ptrdiff_t>((k + 1) * stride));
    std::vector<float> want(single_b.begin() + static_cast<std::ptrdiff_t>(k * stride),
                            single_b.begin() + static_cast<std::ptrdiff_t>((k + 1) * stride));
    EXPECT_LT(RelativeError(got, want), tolerance) << "emission " << k;
  }
}

// The coupling's owner may free G once the last channel is assembled: the
// callback comes once, after every assembly, and the system is the same.
TEST(RadiositySystemTest, CouplingIsReleasedAfterTheLastAssemblyAndNotReadAgain) {
  const int n = 300;
  SyntheticOptions o = RandomOptions(n, 5);
  o.zero_rho_fraction = 0.1;
  const SyntheticSystem sys = MakeSyntheticSystem(o);
  const auto plain = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(plain.ok());
  SymmetricCoupling copy(n);
  std::copy(sys.coupling.packed().begin(), sys.coupling.packed().end(), copy.packed().begin());
  RadiosityInput in{sys.area_m2, sys.reflectance, &copy};
  int calls = 0;
  in.coupling_done = [&] {
    ++calls;
    copy = SymmetricCoupling();  // what the pipeline does: frees G
  };
  const auto released = RadiositySystem::Build(in);
  ASSERT_TRUE(released.ok()) << released.status().ToString();
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(copy.n(), 0);
  EXPECT_EQ(released->report().num_factors, 3);
  const std::vector<float> e = RandomEmission(n, 0.2, 3);
  std::vector<float> a(e.size()), b(e.size());
  ASSERT_TRUE(plain->Solve(e, a).ok());
  ASSERT_TRUE(released->Solve(e, b).ok());
  EXPECT_EQ(a, b);
}

TEST(RadiositySystemTest, BatchEqualsSingleSolves) {
  const int n = 700;
  const SyntheticSystem sys = MakeSyntheticSystem(RandomOptions(n, 12));
  for (Scalar s : {Scalar::kFloat, Scalar::kDouble}) {
    auto solver = RadiositySystem::Build(sys.input(), {.scalar = s});
    ASSERT_TRUE(solver.ok());
    ExpectBatchEqualsSingleSolves(*solver, n, 9, 40, s == Scalar::kFloat ? 1e-6 : 1e-7);
  }
}

// Above RfpCholesky's kMinMultiRhsOrder a float batch runs its channel
// factors side by side on the cores (the third split by columns on two
// cores), through the few-right-hand-side kernels; it must still equal the
// single solves, which run the three factors together on every core
// (RfpCholesky::SolveTogether) and gather the black patches' light through
// the kernels rather than OpenBLAS.
TEST(RadiositySystemTest, SideBySideBatchEqualsSingleSolves) {
  const int n = RfpCholesky<float>::kMinMultiRhsOrder + 7;
  SyntheticOptions options = RandomOptions(n, 14);
  options.zero_rho_fraction = 0.1;  // black patches: the passive coupling, both ways
  const SyntheticSystem sys = MakeSyntheticSystem(options);
  auto solver = RadiositySystem::Build(sys.input(), {.scalar = Scalar::kFloat});
  ASSERT_TRUE(solver.ok());
  ASSERT_EQ(solver->report().num_factors, 3);
  ExpectBatchEqualsSingleSolves(*solver, n, 5, 60, 1e-5);
}

// SolveColumns reads each emission from, and writes each radiosity to, a
// buffer of its own (the service's request path): bit-identical to
// SolveBatch of the same emissions laid end to end, for every factor layout
// (one shared factor, three factors one after another, three side by side),
// black patches included.
TEST(RadiositySystemTest, SolveColumnsEqualsSolveBatchBitForBit) {
  const int big = RfpCholesky<float>::kMinMultiRhsOrder + 7;
  for (const auto& [n, seed, grey] :
       {std::tuple{300, 21, true}, std::tuple{300, 22, false}, std::tuple{big, 23, false}}) {
    SyntheticOptions options = RandomOptions(n, static_cast<uint64_t>(seed));
    options.distinct_channels = !grey;
    options.zero_rho_fraction = 0.1;  // black patches: the passive coupling too
    const SyntheticSystem sys = MakeSyntheticSystem(options);
    auto solver = RadiositySystem::Build(sys.input(), {.scalar = Scalar::kFloat});
    ASSERT_TRUE(solver.ok());
    const int count = 5;
    const std::size_t stride = static_cast<std::size_t>(n) * 3;
    std::vector<float> all;
    std::vector<std::vector<float>> each, out(count, std::vector<float>(stride, -1.0f));
    for (int k = 0; k < count; ++k) {
      each.push_back(RandomEmission(n, 0.1 + 0.1 * k, static_cast<uint64_t>(seed * 10 + k)));
      all.insert(all.end(), each.back().begin(), each.back().end());
    }
    std::vector<float> batch_b(all.size());
    ASSERT_TRUE(solver->SolveBatch(count, all, batch_b).ok());
    std::vector<std::span<const float>> in(each.begin(), each.end());
    std::vector<std::span<float>> to(out.begin(), out.end());
    ASSERT_TRUE(solver->SolveColumns(in, to).ok());
    for (int k = 0; k < count; ++k) {
      const auto first = batch_b.begin() + static_cast<std::ptrdiff_t>(k * stride);
      EXPECT_TRUE(std::equal(first, first + static_cast<std::ptrdiff_t>(stride),
                             out[static_cast<std::size_t>(k)].begin()))
          << "n " << n << " factors " << solver->report().num_factors << " emission " << k;
    }
  }
}

TEST(RadiositySystemDeathTest, SolveColumnsChecksItsSizes) {
  const SyntheticSystem sys = MakeSyntheticSystem(RandomOptions(20, 5));
  auto solver = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(solver.ok());
  const std::vector<float> e(59, 1.0f);
  std::vector<float> b(60);
  const std::span<const float> in[] = {e};
  const std::span<float> out[] = {b};
  EXPECT_DEATH((void)solver->SolveColumns(in, out), "CHECK failed.*\\(59 vs 60\\)");
}

TEST(RadiositySystemTest, ResidentFactorIsHalfStorage) {
  const int n = 1001;
  const SyntheticSystem sys = MakeSyntheticSystem(RandomOptions(n, 13));
  for (Scalar s : {Scalar::kFloat, Scalar::kDouble}) {
    auto solver = RadiositySystem::Build(sys.input(), {.scalar = s});
    ASSERT_TRUE(solver.ok());
    const std::size_t scalar_bytes = s == Scalar::kFloat ? 4 : 8;
    for (int k = 0; k < solver->report().num_factors; ++k) {
      const int na = solver->report().factor_active_patches[static_cast<std::size_t>(k)];
      EXPECT_EQ(solver->factor_bytes(k),
                static_cast<std::size_t>(na) * (na + 1) / 2 * scalar_bytes);
      EXPECT_LE(double(solver->factor_bytes(k)), 0.55 * n * n * double(scalar_bytes));
    }
  }
}

TEST(RadiositySystemTest, OverfullRowsAreRescaledAndReported) {
  SyntheticOptions o = RandomOptions(200, 14);
  o.closure_min = o.closure_max = 1.0;
  o.rho_min = 0.9;
  o.rho_max = 0.98;
  SyntheticSystem sys = MakeSyntheticSystem(o);
  // Row 17 sees 10% more than its hemisphere: non-physical, as numerical
  // form factors can be. Spread the excess over its pairs symmetrically.
  for (int j = 0; j < 200; ++j) {
    if (j == 17) continue;
    float& g = j < 17 ? sys.coupling.at(17, j) : sys.coupling.at(j, 17);
    g *= 1.1f;
  }
  auto solver = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(solver.ok()) << solver.status().ToString();
  const AssemblyReport& r = solver->report();
  EXPECT_GE(r.rows_rescaled, 1);
  EXPECT_EQ(r.max_excess_patch, 17);
  EXPECT_NEAR(r.max_row_excess, 0.1, 0.01);
  EXPECT_NE(r.ToString().find("rows rescaled"), std::string::npos);
  // The rescaled system is still a valid radiosity system: positive, finite.
  const std::vector<float> e = RandomEmission(200, 0.3, 1);
  std::vector<float> b(e.size());
  ASSERT_TRUE(solver->Solve(e, b).ok());
  for (std::size_t v = 0; v < b.size(); ++v) ASSERT_GE(b[v], e[v]);
}

TEST(RadiositySystemTest, ProgressAndCancellation) {
  const SyntheticSystem sys = MakeSyntheticSystem(RandomOptions(1500, 15));
  double last = -1;
  JobHooks hooks;
  hooks.progress = [&](double f) {
    EXPECT_GE(f, last);
    last = f;
  };
  ASSERT_TRUE(RadiositySystem::Build(sys.input(), {}, hooks).ok());
  EXPECT_DOUBLE_EQ(last, 1.0);

  CancellationToken token;
  hooks.cancel = &token;
  hooks.progress = [&](double f) {
    if (f > 0.5) token.Cancel();  // during the second of three channel factors
  };
  auto cancelled = RadiositySystem::Build(sys.input(), {}, hooks);
  EXPECT_EQ(cancelled.status().code(), StatusCode::kCancelled);
}

// --- Rejected input: every case names the element and its value. ---

struct BadInputCase {
  const char* name;
  void (*mutate)(SyntheticSystem&);
  const char* must_mention;
};

class RejectedInputTest : public ::testing::TestWithParam<BadInputCase> {};

TEST_P(RejectedInputTest, IsInvalidArgumentNamingElement) {
  SyntheticSystem sys = MakeSyntheticSystem(RandomOptions(30, 16));
  GetParam().mutate(sys);
  auto solver = RadiositySystem::Build(sys.input());
  ASSERT_FALSE(solver.ok());
  EXPECT_EQ(solver.status().code(), StatusCode::kInvalidArgument) << solver.status().ToString();
  EXPECT_NE(solver.status().message().find(GetParam().must_mention), std::string::npos)
      << solver.status().message();
}

INSTANTIATE_TEST_SUITE_P(
    Cases, RejectedInputTest,
    ::testing::Values(
        BadInputCase{"RhoOne", [](SyntheticSystem& s) { s.reflectance[4][1] = 1.0f; },
                     "patch 4: reflectance green = 1 is not in [0, 1)"},
        BadInputCase{"RhoAboveOne", [](SyntheticSystem& s) { s.reflectance[5][0] = 1.5f; },
                     "patch 5: reflectance red = 1.5"},
        BadInputCase{"RhoNegative", [](SyntheticSystem& s) { s.reflectance[6][2] = -0.25f; },
                     "patch 6: reflectance blue = -0.25"},
        BadInputCase{"RhoNan", [](SyntheticSystem& s) { s.reflectance[7][0] = std::nanf(""); },
                     "patch 7: reflectance red = nan"},
        BadInputCase{"RhoInf", [](SyntheticSystem& s) { s.reflectance[8][0] = INFINITY; },
                     "patch 8: reflectance red = inf"},
        BadInputCase{"AreaZero", [](SyntheticSystem& s) { s.area_m2[9] = 0.0; },
                     "patch 9: area_m2 = 0"},
        BadInputCase{"AreaNegative", [](SyntheticSystem& s) { s.area_m2[10] = -2.0; },
                     "patch 10: area_m2 = -2"},
        BadInputCase{"AreaNan", [](SyntheticSystem& s) { s.area_m2[11] = std::nan(""); },
                     "patch 11: area_m2 = nan"},
        BadInputCase{"CouplingNegative", [](SyntheticSystem& s) { s.coupling.at(12, 3) = -0.5f; },
                     "coupling G(12, 3) = -0.5"},
        BadInputCase{"CouplingNan",
                     [](SyntheticSystem& s) { s.coupling.at(13, 13) = std::nanf(""); },
                     "coupling G(13, 13) = nan"},
        BadInputCase{"ReflectanceCountMismatch",
                     [](SyntheticSystem& s) { s.reflectance.pop_back(); },
                     "reflectance has 29 patches, area has 30"},
        BadInputCase{"CouplingSizeMismatch",
                     [](SyntheticSystem& s) { s.coupling = SymmetricCoupling(29); },
                     "coupling is 29 x 29, expected 30"}),
    [](const ::testing::TestParamInfo<BadInputCase>& p) { return std::string(p.param.name); });

TEST(RadiositySystemTest, MissingCouplingRejected) {
  std::vector<double> area{1.0};
  std::vector<Rgb> rho{{0.5f, 0.5f, 0.5f}};
  auto solver = RadiositySystem::Build({area, rho, nullptr});
  EXPECT_EQ(solver.status().code(), StatusCode::kInvalidArgument);
}

TEST(RadiositySystemTest, BadEmissionRejectedAndOutputUntouched) {
  const SyntheticSystem sys = MakeSyntheticSystem(RandomOptions(30, 17));
  auto solver = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(solver.ok());
  std::vector<float> e(90, 1.0f), b(90, -7.0f);
  e[5 * 3 + 1] = -1.0f;
  Status s = solver->Solve(e, b);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("patch 5: emission green = -1"), std::string::npos) << s.message();
  e[5 * 3 + 1] = std::nanf("");
  EXPECT_EQ(solver->Solve(e, b).code(), StatusCode::kInvalidArgument);
  for (float v : b) EXPECT_EQ(v, -7.0f);

  std::vector<float> short_e(89, 1.0f);
  s = solver->Solve(short_e, b);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("emission has 89 values, expected 90"), std::string::npos);
  std::vector<float> short_b(10);
  EXPECT_EQ(solver->Solve(std::vector<float>(90, 1.0f), short_b).code(),
            StatusCode::kInvalidArgument);
  std::vector<float> e2(180, 1.0f), b2(180);
  e2[90 + 4 * 3] = INFINITY;
  s = solver->SolveBatch(2, e2, b2);
  EXPECT_NE(s.message().find("emission 1, patch 4: emission red = inf"), std::string::npos)
      << s.message();
}

}  // namespace
}  // namespace relight::engine

namespace relight::engine {
namespace {

// Copies every part of a built system (as storage would write and read it).
template <typename T>
std::vector<ChannelSystem<T>> CopyParts(const std::vector<ChannelSystem<T>>& in) {
  std::vector<ChannelSystem<T>> out;
  for (const ChannelSystem<T>& s : in) {
    ChannelSystem<T> c;
    c.active = s.active;
    c.passive = s.passive;
    c.sqrt_d = s.sqrt_d;
    c.passive_coupling = HugeBuffer<T>(s.passive_coupling.size());
    std::copy(s.passive_coupling.span().begin(), s.passive_coupling.span().end(),
              c.passive_coupling.data());
    HugeBuffer<T> rfp(s.factor.data().size());
    std::copy(s.factor.data().span().begin(), s.factor.data().span().end(), rfp.data());
    c.factor = RfpCholesky<T>::FromRfpArray(s.factor.n(), true, std::move(rfp)).value();
    out.push_back(std::move(c));
  }
  return out;
}

TEST(RadiositySystemFromPartsTest, RoundTripSolvesIdentically) {
  SyntheticOptions o = RandomOptions(300, 21);
  o.zero_rho_fraction = 0.1;
  const SyntheticSystem sys = MakeSyntheticSystem(o);
  auto built = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(built.ok());
  auto again =
      RadiositySystem::FromParts<float>(300, built->report(), CopyParts(*built->float_systems()));
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  const std::vector<float> e = RandomEmission(300, 0.3, 2);
  std::vector<float> b1(e.size()), b2(e.size());
  ASSERT_TRUE(built->Solve(e, b1).ok());
  ASSERT_TRUE(again->Solve(e, b2).ok());
  EXPECT_EQ(b1, b2);  // bit-identical
}

TEST(RadiositySystemFromPartsTest, InconsistentPartsAreDataLoss) {
  SyntheticOptions o = RandomOptions(50, 22);
  o.zero_rho_fraction = 0.2;
  const SyntheticSystem sys = MakeSyntheticSystem(o);
  auto built = RadiositySystem::Build(sys.input());
  ASSERT_TRUE(built.ok());
  using Mutation = void (*)(std::vector<ChannelSystem<float>>&, AssemblyReport&);
  const Mutation mutations[] = {
      [](auto& s, auto&) { s[0].active.pop_back(); },
      [](auto& s, auto&) { std::swap(s[0].active[0], s[0].active[1]); },
      [](auto& s, auto&) { s[1].sqrt_d[3] = -1.0f; },
      [](auto& s, auto&) { s[2].sqrt_d.pop_back(); },
      [](auto& s, auto&) { s[0].passive_coupling = HugeBuffer<float>(1); },
      [](auto& s, auto&) { s.pop_back(); },
      [](auto&, auto& r) { r.channel_factor[1] = 7; },
  };
  for (std::size_t m = 0; m < std::size(mutations); ++m) {
    std::vector<ChannelSystem<float>> parts = CopyParts(*built->float_systems());
    AssemblyReport report = built->report();
    mutations[m](parts, report);
    auto again = RadiositySystem::FromParts<float>(50, report, std::move(parts));
    EXPECT_EQ(again.status().code(), StatusCode::kDataLoss) << "mutation " << m;
  }
}

}  // namespace
}  // namespace relight::engine
