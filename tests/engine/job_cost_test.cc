#include "server/engine/job_cost.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "tests/support/synthetic_system.h"

namespace relight::engine {
namespace {

using testing::MakeSyntheticSystem;
using testing::SyntheticOptions;

// The model's bytes are the bytes a real build allocates: G, and per factor
// the RFP array and the black patches' coupling.
TEST(JobCostTest, PeakBytesAreWhatABuiltSystemHolds) {
  for (const bool distinct : {true, false}) {
    SyntheticOptions o;
    o.num_patches = 301;
    o.distinct_channels = distinct;
    o.zero_rho_fraction = 0.2;
    const auto sys = MakeSyntheticSystem(o);
    for (Scalar scalar : {Scalar::kFloat, Scalar::kDouble}) {
      auto built = RadiositySystem::Build(sys.input(), {.scalar = scalar});
      ASSERT_TRUE(built.ok()) << built.status().ToString();
      const JobShape shape = ShapeOf(sys.reflectance, scalar);
      ASSERT_EQ(static_cast<int>(shape.factor_orders.size()), built->report().num_factors);
      uint64_t factors = 0;
      auto add = [&](const auto* systems) {
        if (systems == nullptr) return;
        for (std::size_t k = 0; k < systems->size(); ++k) {
          const auto& cs = (*systems)[k];
          EXPECT_EQ(shape.factor_orders[k], static_cast<int64_t>(cs.active.size()));
          factors += built->factor_bytes(static_cast<int>(k)) +
                     cs.passive_coupling.size() * sizeof(cs.passive_coupling[0]);
        }
      };
      add(built->float_systems());
      add(built->double_systems());
      const PeakMemory peak = PeakBytes(shape);
      EXPECT_EQ(peak.coupling_bytes, sys.coupling.size_bytes());
      EXPECT_EQ(peak.factor_bytes, factors) << "distinct " << distinct;
      EXPECT_GT(peak.overhead_bytes, 0u);
      EXPECT_EQ(peak.total(), peak.coupling_bytes + peak.factor_bytes + peak.overhead_bytes);
    }
  }
}

TEST(JobCostTest, ShapeGroupsIdenticalChannelsAndCountsReflectingPatches) {
  // R and G identical, B different; the last patch is black in B only.
  const std::vector<Rgb> rho = {{0.5f, 0.5f, 0.2f}, {0.7f, 0.7f, 0.3f}, {0.1f, 0.1f, 0.0f}};
  const JobShape shape = ShapeOf(rho, Scalar::kDouble);
  EXPECT_EQ(shape.num_patches, 3);
  EXPECT_EQ(shape.scalar, Scalar::kDouble);
  EXPECT_EQ(shape.factor_orders, (std::vector<int64_t>{3, 2}));
}

// The largest count that fits: n fits, n + 1 does not, and three float
// channels cost G (4 bytes per pair) plus 3 x 4: about 8 n^2 bytes, so
// 20 GB holds about 50,000 patches.
TEST(JobCostTest, MaxPatchesIsTheLargestCountThatFits) {
  for (const int channels : {1, 3}) {
    for (const Scalar scalar : {Scalar::kFloat, Scalar::kDouble}) {
      for (const uint64_t budget : {uint64_t{1} << 30, uint64_t{20'000'000'000}}) {
        const int64_t n = MaxPatchesWithin(budget, channels, scalar);
        auto peak = [&](int64_t m) {
          return PeakBytes({m, std::vector<int64_t>(static_cast<std::size_t>(channels), m), scalar})
              .total();
        };
        ASSERT_GT(n, 0);
        EXPECT_LE(peak(n), budget);
        EXPECT_GT(peak(n + 1), budget);
        const double per_pair = 4.0 + channels * (scalar == Scalar::kFloat ? 4 : 8);
        // per_pair n^2 / 2 bytes fill the budget, less the fixed allowance
        // of 256 MiB (and, a little more, the per-patch bytes).
        const double b = static_cast<double>(budget);
        EXPECT_LT(static_cast<double>(n), std::sqrt(2.0 * b / per_pair));
        EXPECT_GT(static_cast<double>(n), 0.98 * std::sqrt(2.0 * (b - (1 << 28)) / per_pair))
            << budget << " " << channels;
      }
    }
  }
  EXPECT_EQ(MaxPatchesWithin(1000, 3, Scalar::kFloat), 0);  // below the fixed allowance
}

// Progress `f` after `elapsed` seconds, the first report having come at
// `first` after `first_s`.
StageProgress At(double f, double elapsed, double first = 0, double first_s = 0) {
  return {.fraction = f,
          .elapsed_s = elapsed,
          .first_fraction = first,
          .since_first_s = f > 0 ? elapsed - first_s : 0};
}

// A stage that runs at a steady pace: from 10% of it on, the ETA is the
// exact time left whatever the prediction said; before, it moves from the
// prediction towards the stage's own pace; the time before the first report
// (setup) does not count; the stages before finishing add what comes after
// them.
TEST(JobCostTest, RemainingSecondsFollowsTheStagePaceFromTenPercent) {
  StagePrediction p;
  p.form_factors_s = 100;
  p.factors = {{.assembly_s = 5, .cholesky_s = 20, .flops = 2e12},
               {.assembly_s = 5, .cholesky_s = 20, .flops = 2e12}};
  EXPECT_DOUBLE_EQ(p.factoring_s(), 50);
  // Form factors run 2.5x faster than predicted, after 3 s of setup (the
  // first report, at 1%, comes 3.4 s in).
  for (double f : {0.11, 0.3, 0.9}) {
    EXPECT_NEAR(RemainingSeconds(p, JobStage::kFormFactors, At(f, 3 + f * 40, 0.01, 3.4)),
                (1 - f) * 40 + 50, 1e-9);
  }
  // Factoring runs 4x slower: from the first report at 0 flops (the end of
  // the first assembly, 5 s predicted, 20 s spent) to half the flops (25 s
  // predicted) 80 s passed; the second factor's 25 s are 100 s at that pace.
  EXPECT_NEAR(RemainingSeconds(p, JobStage::kFactoring, At(0.5, 100, 1e-9, 20)), 100, 1e-6);
  // Nothing reported yet: the prediction less the time spent.
  EXPECT_DOUBLE_EQ(RemainingSeconds(p, JobStage::kFormFactors, At(0, 0)), 150);
  EXPECT_DOUBLE_EQ(RemainingSeconds(p, JobStage::kFactoring, At(0, 3)), 47);
  // Early on (5% of the flops: 7 s predicted, 43 s left; 4x slower), halfway
  // between the prediction and the pace.
  const double early = RemainingSeconds(p, JobStage::kFactoring, At(0.05, 20 + 4 * 2, 1e-9, 20));
  EXPECT_NEAR(early, (0.5 * 4 + 0.5) * 43, 1e-6);
  EXPECT_DOUBLE_EQ(RemainingSeconds(p, JobStage::kFactoring, At(1, 7, 0.1, 1)), 0);

  // Finishing (responses, the cache write) is predicted only; the stages
  // before it add it to theirs.
  p.finishing_s = 4;
  EXPECT_DOUBLE_EQ(RemainingSeconds(p, JobStage::kFormFactors, At(0, 0)), 154);
  EXPECT_NEAR(RemainingSeconds(p, JobStage::kFactoring, At(0.5, 100, 1e-9, 20)), 104, 1e-6);
  EXPECT_DOUBLE_EQ(RemainingSeconds(p, JobStage::kFinishing, At(0, 1)), 3);
  EXPECT_DOUBLE_EQ(RemainingSeconds(p, JobStage::kFinishing, At(0, 10)), 1);  // overrun
}

// The factorization model against the Cholesky flop count: n^3 / 3 at
// gemm x n / (n + n0), with assembly at its own rate and the finish at its
// bytes over its rate.
TEST(JobCostTest, PredictedFactoringIsFlopsOverTheModelledRate) {
  MachineRates r;
  r.gemm_gflops = 200;
  r.factor_n0 = 700;
  r.assembly_entries_per_s = 1e9;
  r.pairs_per_s = 1e7;
  r.finish_bytes_per_s = 1e9;
  const JobShape shape{8000, {8000, 4000}, Scalar::kFloat};
  const StagePrediction p = PredictStages(shape, r);
  EXPECT_NEAR(p.form_factors_s, 8000.0 * 7999 / 2 / 1e7, 1e-9);
  ASSERT_EQ(p.factors.size(), 2u);
  EXPECT_NEAR(p.factors[1].cholesky_s, 4000.0 * 4000 * 4000 / 3 / (200e9 * 4000 / 4700), 1e-9);
  const double flops_s = 8000.0 * 8000 * 8000 / 3 / (200e9 * 8000 / 8700) +
                         4000.0 * 4000 * 4000 / 3 / (200e9 * 4000 / 4700);
  EXPECT_NEAR(p.factoring_s(), flops_s + 2 * 8000.0 * 8001 / 2 / 1e9, 1e-9);
  EXPECT_NEAR(p.finishing_s, static_cast<double>(PeakBytes(shape).factor_bytes) / 1e9, 1e-12);
}

TEST(JobCostTest, MachineMemoryIsKnown) {
  const uint64_t bytes = PhysicalMemoryBytes();
  EXPECT_GT(bytes, uint64_t{256} << 20);
  EXPECT_LT(bytes, uint64_t{1} << 50);
}

}  // namespace
}  // namespace relight::engine
