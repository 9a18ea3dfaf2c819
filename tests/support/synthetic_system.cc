#include "tests/support/synthetic_system.h"

#include <cmath>
#include <random>

#include "server/engine/parallel.h"

namespace relight::testing {

SyntheticSystem MakeSyntheticSystem(const SyntheticOptions& o) {
  const int n = o.num_patches;
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  SyntheticSystem sys{std::vector<double>(static_cast<std::size_t>(n)),
                      std::vector<engine::Rgb>(static_cast<std::size_t>(n)),
                      engine::SymmetricCoupling(n)};
  std::vector<double> x(static_cast<std::size_t>(n)), y(static_cast<std::size_t>(n)),
      target(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const auto u = static_cast<std::size_t>(i);
    x[u] = unit(rng);
    y[u] = unit(rng);
    sys.area_m2[u] = 0.5 + unit(rng);
    target[u] = sys.area_m2[u] * (o.closure_min + (o.closure_max - o.closure_min) * unit(rng));
    const bool black = unit(rng) < o.zero_rho_fraction;
    const double r0 = o.rho_min + (o.rho_max - o.rho_min) * unit(rng);
    for (int c = 0; c < engine::kNumChannels; ++c) {
      const double r = o.distinct_channels ? o.rho_min + (o.rho_max - o.rho_min) * unit(rng) : r0;
      sys.reflectance[u][static_cast<std::size_t>(c)] = black ? 0.0f : static_cast<float>(r);
    }
  }
  // Unbalanced kernel G0 (double, to balance accurately), lower packed.
  std::vector<double> g0(engine::SymmetricCoupling::PackedSize(n));
  const double inv_w2 = 1.0 / (o.kernel_width * o.kernel_width);
  engine::ParallelFor(0, n, 64, [&](int i0, int i1) {
    for (int i = i0; i < i1; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      double* row = g0.data() + engine::SymmetricCoupling::RowOffset(i);
      for (int j = 0; j < i; ++j) {
        const auto uj = static_cast<std::size_t>(j);
        double dx = std::abs(x[ui] - x[uj]), dy = std::abs(y[ui] - y[uj]);
        dx = std::min(dx, 1.0 - dx);
        dy = std::min(dy, 1.0 - dy);
        row[j] = sys.area_m2[ui] * sys.area_m2[uj] *
                 (std::exp(-(dx * dx + dy * dy) * inv_w2) + o.kernel_floor);
      }
      row[i] = 0.0;  // planar patches do not see themselves
    }
  });
  // Symmetric Sinkhorn: find t with t_i sum_j G0_ij t_j = target_i.
  std::vector<double> t(static_cast<std::size_t>(n), 1.0), sum(static_cast<std::size_t>(n));
  for (int iter = 0; iter < 60; ++iter) {
    std::fill(sum.begin(), sum.end(), 0.0);
    for (int i = 0; i < n; ++i) {
      const double* row = g0.data() + engine::SymmetricCoupling::RowOffset(i);
      double own = 0;
      const double ti = t[static_cast<std::size_t>(i)];
      for (int j = 0; j < i; ++j) {
        own += row[j] * t[static_cast<std::size_t>(j)];
        sum[static_cast<std::size_t>(j)] += row[j] * ti;
      }
      sum[static_cast<std::size_t>(i)] += own;
    }
    for (int i = 0; i < n; ++i) {
      const auto u = static_cast<std::size_t>(i);
      if (sum[u] > 0) t[u] = std::sqrt(t[u] * target[u] / sum[u]);
    }
  }
  // Tiny systems may have no exact balance (two patches of different areas
  // cannot both be closed); cap every row at its target so the result is
  // always physically valid.
  std::fill(sum.begin(), sum.end(), 0.0);
  for (int i = 0; i < n; ++i) {
    const double* row = g0.data() + engine::SymmetricCoupling::RowOffset(i);
    for (int j = 0; j < i; ++j) {
      const double g = t[static_cast<std::size_t>(i)] * row[j] * t[static_cast<std::size_t>(j)];
      sum[static_cast<std::size_t>(i)] += g;
      sum[static_cast<std::size_t>(j)] += g;
    }
  }
  std::vector<double> cap(static_cast<std::size_t>(n), 1.0);
  for (std::size_t u = 0; u < cap.size(); ++u) {
    if (sum[u] > target[u] * (1 + 1e-12)) cap[u] = target[u] / sum[u];
  }
  for (int i = 0; i < n; ++i) {
    const double* row = g0.data() + engine::SymmetricCoupling::RowOffset(i);
    std::span<float> out = sys.coupling.row(i);
    for (int j = 0; j <= i; ++j) {
      const auto ui = static_cast<std::size_t>(i), uj = static_cast<std::size_t>(j);
      out[uj] = static_cast<float>(cap[ui] * cap[uj] * t[ui] * row[j] * t[uj]);
    }
  }
  return sys;
}

std::vector<float> RandomEmission(int n, double emitter_fraction, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<float> e(static_cast<std::size_t>(n) * engine::kNumChannels, 0.0f);
  for (int i = 0; i < n; ++i) {
    if (unit(rng) >= emitter_fraction) continue;
    for (int c = 0; c < engine::kNumChannels; ++c) {
      e[static_cast<std::size_t>(i) * engine::kNumChannels + static_cast<std::size_t>(c)] =
          static_cast<float>(10.0 * unit(rng));
    }
  }
  return e;
}

}  // namespace relight::testing
