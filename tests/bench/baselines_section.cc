#include "tests/bench/baselines_section.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "tests/support/iterative_solvers.h"
#include "tests/support/synthetic_system.h"

namespace relight::bench {
namespace {

using engine::RadiositySystem;
using engine::Scalar;

// Error of an answer against the reference over all three channels pooled:
// relative RMS weighted by area, and the largest difference over the largest
// reference value.
struct ErrorSum {
  double d2 = 0, w2 = 0, dmax = 0, wmax = 0;
  template <typename T>
  void Add(const std::vector<T>& b, const std::vector<double>& ref,
           const std::vector<double>& area) {
    for (std::size_t i = 0; i < b.size(); ++i) {
      const double d = double(b[i]) - ref[i];
      d2 += area[i] * d * d;
      w2 += area[i] * ref[i] * ref[i];
      dmax = std::max(dmax, std::abs(d));
      wmax = std::max(wmax, std::abs(ref[i]));
    }
  }
  double rms() const { return w2 > 0 ? std::sqrt(d2 / w2) : 0.0; }
  double max() const { return wmax > 0 ? dmax / wmax : 0.0; }
};

struct Figures {
  std::string key, label, stop;
  double seconds = 0;
  int iterations = 0;     // most over the channels (sweeps or steps)
  bool converged = true;  // or, for a snapshot, reached in every channel
  double passes = 0;      // matrix passes, all channels
  double absorbed = 1;    // least absorbed fraction over the channels
  bool shooting = false, snapshot = false, ambient = false;
  ErrorSum err, err_ambient;
};

void Accumulate(Figures& f, const testing::IterativeResult& r) {
  f.seconds += r.seconds;
  f.iterations = std::max(f.iterations, r.iterations);
  f.converged = f.converged && r.converged;
  f.passes += r.matrix_passes;
}

template <typename T>
void RunRoom(double rho_mean, int n, Scalar scalar, const BaselinesOptions& opt,
             const Machine& machine, Json& list) {
  constexpr double kHalfWidth = 0.04;
  testing::SyntheticOptions o;
  o.num_patches = n;
  o.rho_min = rho_mean - kHalfWidth;
  o.rho_max = rho_mean + kHalfWidth;
  o.seed = 42 + static_cast<uint64_t>(n);  // the rooms differ only in rho
  const testing::SyntheticSystem sys = testing::MakeSyntheticSystem(o);
  auto built = RadiositySystem::Build(sys.input(), {.scalar = scalar});
  if (!built.ok()) {
    std::fprintf(stderr, "baselines n = %d: %s\n", n, built.status().ToString().c_str());
    std::exit(1);
  }
  const std::vector<float> e1 = testing::RandomEmission(n, 0.05, 7);
  std::vector<float> b1(e1.size());
  const double solve_1 = MedianSeconds(opt.repeats, [&] { (void)built->Solve(e1, b1); });
  std::size_t factor_bytes_all = 0;  // both triangular solves read each factor
  for (int k = 0; k < built->report().num_factors; ++k) factor_bytes_all += built->factor_bytes(k);
  const double solve_gbps = 2.0 * double(factor_bytes_all) / solve_1 / 1e9;
  // The reference: back-substitution with a double factor (the float
  // factor's own error, ~kappa x 1e-7, would hide the 1e-6 solves').
  std::vector<double> ref(e1.size());
  {
    std::vector<double> ed(e1.begin(), e1.end());
    auto exact = RadiositySystem::Build(sys.input(), {.scalar = Scalar::kDouble});
    if (!exact.ok() || !exact->Solve(ed, ref).ok()) {
      std::fprintf(stderr, "baselines n = %d: the double reference failed\n", n);
      std::exit(1);
    }
  }
  ErrorSum direct_err;
  {
    std::vector<double> area3;
    for (double a : sys.area_m2) area3.insert(area3.end(), 3, a);
    direct_err.Add(b1, ref, area3);
  }

  Figures f[9];
  const char* keys[9] = {"jacobi",         "gauss_seidel",   "pcg",
                         "southwell_95",   "southwell_99",   "southwell",
                         "progressive_95", "progressive_99", "progressive"};
  const char* labels[9] = {"Jacobi",    "Gauss-Seidel", "PCG",        "Southwell", "Southwell",
                           "Southwell", "prog. ref.",   "prog. ref.", "prog. ref."};
  const char* stops[9] = {"1e-6", "1e-6",     "1e-6",     "95% abs.", "99% abs.",
                          "1e-6", "95% abs.", "99% abs.", "1e-6"};
  for (int k = 0; k < 9; ++k) {
    f[k].key = keys[k];
    f[k].label = labels[k];
    f[k].stop = stops[k];
    f[k].shooting = k >= 3;
    f[k].snapshot = k == 3 || k == 4 || k == 6 || k == 7;
    f[k].ambient = k >= 6;
  }
  const auto un = static_cast<std::size_t>(n);
  for (int c = 0; c < engine::kNumChannels; ++c) {
    std::vector<T> e(un), b(un);
    std::vector<double> ref_c(un);
    for (std::size_t i = 0; i < un; ++i) {
      e[i] = static_cast<T>(e1[i * 3 + static_cast<std::size_t>(c)]);
      ref_c[i] = ref[i * 3 + static_cast<std::size_t>(c)];
    }
    {
      const testing::DenseChannel<T> dense = testing::MakeDenseChannel<T>(sys.input(), c);
      using Solver = testing::IterativeResult (*)(const testing::DenseChannel<T>&,
                                                  std::span<const T>, std::span<T>, double, int);
      const Solver solvers[3] = {testing::SolveJacobi<T>, testing::SolveGaussSeidel<T>,
                                 testing::SolvePcg<T>};
      for (int k = 0; k < 3; ++k) {
        Accumulate(f[k], solvers[k](dense, e, b, 1e-6, 20000));
        f[k].err.Add(b, ref_c, sys.area_m2);
      }
    }
    const testing::ShootingKind kinds[2] = {testing::ShootingKind::kSouthwell,
                                            testing::ShootingKind::kProgressiveRefinement};
    for (int m = 0; m < 2; ++m) {
      const testing::ShootingChannel<T> ch =
          testing::MakeShootingChannel<T>(sys.input(), c, kinds[m]);
      const testing::ShootingResult<T> r =
          testing::SolveShooting<T>(ch, e, b,
                                    {.tol = 1e-6,
                                     .max_steps = 2000L * n,
                                     .max_seconds = opt.max_seconds_per_channel,
                                     .absorbed_targets = {0.95, 0.99}});
      for (int s = 0; s < 2; ++s) {
        Figures& fs = f[3 + 3 * m + s];
        const testing::ShootingSnapshot<T>& snap = r.snapshots[static_cast<std::size_t>(s)];
        fs.converged = fs.converged && snap.reached;
        if (!snap.reached) continue;
        fs.seconds += snap.seconds;
        fs.iterations = std::max(fs.iterations, snap.steps);
        fs.passes += double(snap.steps) / n;
        fs.absorbed = std::min(fs.absorbed, snap.energy.absorbed_fraction());
        fs.err.Add(snap.b, ref_c, sys.area_m2);
        fs.err_ambient.Add(snap.b_ambient, ref_c, sys.area_m2);
      }
      Figures& ff = f[5 + 3 * m];
      Accumulate(ff, r.result);
      ff.absorbed = std::min(ff.absorbed, r.energy.absorbed_fraction());
      ff.err.Add(b, ref_c, sys.area_m2);
      ff.err_ambient.Add(r.b_ambient, ref_c, sys.area_m2);
    }
  }

  const double matrix_bytes = double(n) * n * sizeof(T);
  Json& j = list.Push(Json());
  j.Set("n", n);
  j.Set("scalar", std::string(engine::ScalarName(scalar)));
  j.Set("rho_mean", rho_mean);
  j.Set("rho_min", o.rho_min);
  j.Set("rho_max", o.rho_max);
  j.Set("solve_1_ms", solve_1 * 1e3);
  j.Set("solve_1_read_gbps", solve_gbps);
  j.Set("solve_1_read_ratio", solve_gbps / machine.read_gbps);
  j.Set("direct_rel_rms", direct_err.rms());
  j.Set("direct_max_rel", direct_err.max());
  j.Set("matrix_bytes", matrix_bytes);
  std::printf(
      "baselines: closed room, rho %.2f-%.2f (mean %.2f), n = %d, %s; back-substitution %.3f ms "
      "(RGB, factor read %.1f GB/s = %.0f%% of read bw), its error vs a double factor: rel RMS "
      "%.1e, max %.1e\n",
      o.rho_min, o.rho_max, rho_mean, n, std::string(engine::ScalarName(scalar)).c_str(),
      solve_1 * 1e3, solve_gbps, 100 * solve_gbps / machine.read_gbps, direct_err.rms(),
      direct_err.max());
  std::printf("  %-12s %-9s %10s %10s %10s %9s %9s %9s %9s  %s\n", "method", "stop", "ms",
              "x back-sub", "iter/steps", "rel RMS", "max rel", "+amb RMS", "+amb max",
              "absorbed / read bandwidth");
  for (const Figures& x : f) {
    const bool have = x.converged || !x.snapshot;
    const std::string p = x.key;
    if (x.snapshot) {
      j.Set(p + "_reached", x.converged);
    } else {
      j.Set(p + "_converged", x.converged);
    }
    if (!have) {
      std::printf("  %-12s %-9s   not reached in every channel (cap %.0f s or %d n steps)\n",
                  x.label.c_str(), x.stop.c_str(), opt.max_seconds_per_channel, 2000);
      continue;
    }
    j.Set(p + "_ms", x.seconds * 1e3);
    j.Set(p + "_ratio", x.seconds / solve_1);
    j.Set(p + "_iterations", x.iterations);
    j.Set(p + "_rel_rms", x.err.rms());
    j.Set(p + "_max_rel", x.err.max());
    char tail[160] = "";
    if (x.shooting) {
      j.Set(p + "_steps_per_n", double(x.iterations) / n);
      j.Set(p + "_absorbed", x.absorbed);
      std::snprintf(tail, sizeof(tail), "%.4f absorbed, %.1f n steps", x.absorbed,
                    double(x.iterations) / n);
    } else {
      const double gbps = x.passes * matrix_bytes / x.seconds / 1e9;
      j.Set(p + "_matrix_passes", x.passes);
      j.Set(p + "_read_gbps", gbps);
      j.Set(p + "_read_ratio", gbps / machine.read_gbps);
      std::snprintf(tail, sizeof(tail), "%.1f GB/s = %.0f%% of read bw", gbps,
                    100 * gbps / machine.read_gbps);
    }
    char amb[48] = "        -         -";
    if (x.ambient) {
      j.Set(p + "_ambient_rel_rms", x.err_ambient.rms());
      j.Set(p + "_ambient_max_rel", x.err_ambient.max());
      std::snprintf(amb, sizeof(amb), "%9.1e %9.1e", x.err_ambient.rms(), x.err_ambient.max());
    }
    std::printf("  %-12s %-9s %10.2f %10.1f %10d %9.1e %9.1e %s  %s%s\n", x.label.c_str(),
                x.stop.c_str(), x.seconds * 1e3, x.seconds / solve_1, x.iterations, x.err.rms(),
                x.err.max(), amb, tail, x.converged ? "" : " (NOT CONVERGED)");
  }
  std::printf("\n");
}

}  // namespace

void RunBaselinesSection(const BaselinesOptions& opt, const Machine& machine, Json& json) {
  Json& list = json.Set("baselines", Json::Array());
  for (double rho : {0.5, 0.8, 0.95}) {
    for (int n : opt.sizes) {
      for (Scalar s : opt.scalars) {
        if (s == Scalar::kFloat) {
          RunRoom<float>(rho, n, s, opt, machine, list);
        } else {
          RunRoom<double>(rho, n, s, opt, machine, list);
        }
      }
    }
  }
}

}  // namespace relight::bench
