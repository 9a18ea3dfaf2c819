// relight-bench: the project's performance figures, each next to the hardware
// limit or the alternative it should be judged against, measured in the same
// run (this machine is shared and noisy: ratios, not bare times).
//
//   relight-bench [--quick] [--n N[,N...]] [--scalar float|double|both]
//                 [--repeats R] [--json FILE]
//
// Sections: machine (BLAS kernel, peak SGEMM/DGEMM, read bandwidth) and
// solver (factorization, single and batched solves, the iterative solvers a
// user would otherwise run). The JSON keys are documented in docs/benchmark.md
// and kept stable.
#include <lapacke.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "server/engine/parallel.h"
#include "server/engine/radiosity_system.h"
#include "server/engine/rfp_cholesky.h"
#include "tests/bench/json_writer.h"
#include "tests/bench/machine.h"
#include "tests/support/iterative_solvers.h"
#include "tests/support/synthetic_system.h"

namespace relight::bench {
namespace {

using engine::RadiositySystem;
using engine::Scalar;
using Clock = std::chrono::steady_clock;

struct Flags {
  bool quick = false;
  std::vector<int> sizes;
  std::vector<Scalar> scalars;
  int repeats = 0;
  std::string json_path;
};

[[noreturn]] void Usage(const char* why) {
  std::fprintf(stderr,
               "relight-bench: %s\n"
               "usage: relight-bench [--quick] [--n N[,N...]] [--scalar float|double|both]\n"
               "                     [--repeats R] [--json FILE]\n"
               "  --quick    n = 1000, 2000, float only, fewer repeats (about 20 s)\n"
               "  --n        patch counts (default 1000,2000,4000,8000)\n"
               "  --scalar   factor scalar type(s) (default both; quick: float)\n"
               "  --json     also write every figure as one JSON object (docs/benchmark.md)\n",
               why);
  std::exit(2);
}

Flags ParseFlags(int argc, char** argv) {
  Flags f;
  std::string scalar;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) Usage(("missing value for " + a).c_str());
      return argv[++i];
    };
    if (a == "--quick") {
      f.quick = true;
    } else if (a == "--n") {
      std::string list = value();
      for (std::size_t pos = 0; pos <= list.size();) {
        const std::size_t comma = std::min(list.find(',', pos), list.size());
        const int n = std::atoi(list.substr(pos, comma - pos).c_str());
        if (n <= 0) Usage(("bad --n value: " + list).c_str());
        f.sizes.push_back(n);
        pos = comma + 1;
      }
    } else if (a == "--scalar") {
      scalar = value();
    } else if (a == "--repeats") {
      f.repeats = std::atoi(value().c_str());
    } else if (a == "--json") {
      f.json_path = value();
    } else if (a == "--help" || a == "-h") {
      Usage("help");
    } else {
      Usage(("unknown flag " + a).c_str());
    }
  }
  if (f.sizes.empty()) {
    f.sizes = f.quick ? std::vector<int>{1000, 2000} : std::vector<int>{1000, 2000, 4000, 8000};
  }
  if (scalar.empty()) scalar = f.quick ? "float" : "both";
  if (scalar == "float" || scalar == "both") f.scalars.push_back(Scalar::kFloat);
  if (scalar == "double" || scalar == "both") f.scalars.push_back(Scalar::kDouble);
  if (f.scalars.empty()) Usage(("bad --scalar value: " + scalar).c_str());
  if (f.repeats <= 0) f.repeats = f.quick ? 5 : 15;
  return f;
}

double Seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Median wall time of `repeats` calls after one warm-up call.
template <typename Fn>
double MedianSeconds(int repeats, Fn&& fn) {
  fn();
  std::vector<double> t;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = Clock::now();
    fn();
    t.push_back(Seconds(t0));
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

struct Machine {
  std::string blas_core;
  int blas_threads = 0;
  double sgemm_gflops = 0, dgemm_gflops = 0;
  double read_gbps = 0, read_gbps_1thread = 0;
};

Machine MeasureMachine(const Flags& flags, Json& json) {
  Machine m;
  m.blas_core = engine::BlasCoreName();
  m.blas_threads = engine::BlasNumThreads();
  const int gemm_n = flags.quick ? 2000 : 4000;
  m.sgemm_gflops = MeasureSgemmGflops(gemm_n, 3);
  m.dgemm_gflops = MeasureDgemmGflops(gemm_n, 3);
  const std::size_t bytes = std::size_t{512} << 20;  // far beyond any cache
  m.read_gbps_1thread = MeasureReadGbps(bytes, 1, 5);
  m.read_gbps = std::max(m.read_gbps_1thread, MeasureReadGbps(bytes, engine::HardwareThreads(), 5));
  Json& j = json.Set("machine", Json());
  j.Set("blas_core", m.blas_core);
  j.Set("blas_threads", m.blas_threads);
  j.Set("openblas_coretype_env", std::getenv("OPENBLAS_CORETYPE") ? std::getenv("OPENBLAS_CORETYPE") : "");
  j.Set("sgemm_gflops", m.sgemm_gflops);
  j.Set("dgemm_gflops", m.dgemm_gflops);
  j.Set("read_gbps", m.read_gbps);
  j.Set("read_gbps_1thread", m.read_gbps_1thread);
  std::printf("machine: BLAS kernel %s (OPENBLAS_CORETYPE=%s), %d BLAS threads\n",
              m.blas_core.c_str(), std::getenv("OPENBLAS_CORETYPE") ? std::getenv("OPENBLAS_CORETYPE") : "unset",
              m.blas_threads);
  std::printf("  peak SGEMM %.1f GFLOP/s, DGEMM %.1f GFLOP/s (n = %d)\n", m.sgemm_gflops,
              m.dgemm_gflops, gemm_n);
  std::printf("  read bandwidth %.1f GB/s (all threads), %.1f GB/s (one thread)\n\n", m.read_gbps,
              m.read_gbps_1thread);
  return m;
}

template <typename T>
const std::vector<engine::ChannelSystem<T>>& Systems(const RadiositySystem& s) {
  if constexpr (std::is_same_v<T, float>) {
    return *s.float_systems();
  } else {
    return *s.double_systems();
  }
}

// Time of LAPACK's own RFP solve (?pftrs) with one right-hand side on factor
// 0: the path a single request must not take.
template <typename T>
double PftrsSeconds(const RadiositySystem& s, int repeats) {
  const auto& f = Systems<T>(s)[0].factor;
  std::vector<T> b(static_cast<std::size_t>(f.n()), T(1));
  return MedianSeconds(repeats, [&] {
    if constexpr (std::is_same_v<T, float>) {
      LAPACKE_spftrs_work(LAPACK_COL_MAJOR, 'N', 'L', f.n(), 1, f.data().data(), b.data(), f.n());
    } else {
      LAPACKE_dpftrs_work(LAPACK_COL_MAJOR, 'N', 'L', f.n(), 1, f.data().data(), b.data(), f.n());
    }
  });
}

template <typename T>
double ChannelSolveSeconds(const RadiositySystem& s, int repeats) {
  const auto& f = Systems<T>(s)[0].factor;
  std::vector<T> b(static_cast<std::size_t>(f.n()), T(1));
  return MedianSeconds(repeats, [&] { f.Solve(b.data()); });
}

struct IterativeTotals {
  double seconds = 0;
  int max_iterations = 0;
  bool converged = true;
};

// The same request (all three channels) through the three iterative solvers.
template <typename T>
void RunIterative(const testing::SyntheticSystem& sys, const std::vector<float>& emission,
                  IterativeTotals totals[3]) {
  const int n = sys.n();
  for (int c = 0; c < engine::kNumChannels; ++c) {
    const testing::DenseChannel<T> dense = testing::MakeDenseChannel<T>(sys.input(), c);
    std::vector<T> e(static_cast<std::size_t>(n)), b(e.size());
    for (int i = 0; i < n; ++i) e[static_cast<std::size_t>(i)] = static_cast<T>(emission[static_cast<std::size_t>(i) * 3 + static_cast<std::size_t>(c)]);
    const testing::IterativeResult r[3] = {
        testing::SolveJacobi<T>(dense, e, b, 1e-6, 20000),
        testing::SolveGaussSeidel<T>(dense, e, b, 1e-6, 20000),
        testing::SolvePcg<T>(dense, e, b, 1e-6, 20000)};
    for (int k = 0; k < 3; ++k) {
      totals[k].seconds += r[k].seconds;
      totals[k].max_iterations = std::max(totals[k].max_iterations, r[k].iterations);
      totals[k].converged = totals[k].converged && r[k].converged;
    }
  }
}

void RunSolver(int n, Scalar scalar, const Flags& flags, const Machine& machine, Json& list) {
  testing::SyntheticOptions o;
  o.num_patches = n;
  // As hard as a closed white room: rows closed, rho 0.7-0.9 (white paint is
  // about 0.8), so the slowest modes decay like 0.8^k for the iterative ones.
  o.rho_min = 0.7;
  o.rho_max = 0.9;
  o.seed = 42 + static_cast<uint64_t>(n);
  auto t0 = Clock::now();
  const testing::SyntheticSystem sys = testing::MakeSyntheticSystem(o);
  const double gen_s = Seconds(t0);

  t0 = Clock::now();
  auto built = RadiositySystem::Build(sys.input(), {.scalar = scalar});
  const double build_s = Seconds(t0);
  if (!built.ok()) {
    std::fprintf(stderr, "n = %d: %s\n", n, built.status().ToString().c_str());
    std::exit(1);
  }
  const RadiositySystem& solver = *built;
  const engine::AssemblyReport& rep = solver.report();
  const bool is_float = scalar == Scalar::kFloat;
  const double peak = is_float ? machine.sgemm_gflops : machine.dgemm_gflops;
  const double factor_s = rep.factor_s / rep.num_factors;  // per channel
  const double factor_gflops = double(n) * n * n / 3.0 / factor_s / 1e9;
  std::size_t factor_bytes_all = 0;
  for (int k = 0; k < rep.num_factors; ++k) factor_bytes_all += solver.factor_bytes(k);
  const std::size_t factor_bytes = solver.factor_bytes(0);
  const std::size_t packed_bytes = engine::RfpCholesky<float>::PackedSize(n) * (is_float ? 4 : 8);

  const std::vector<float> e1 = testing::RandomEmission(n, 0.05, 7);
  std::vector<float> b1(e1.size());
  const int reps = flags.repeats;
  const double solve_1 = MedianSeconds(reps, [&] { (void)solver.Solve(e1, b1); });
  auto batch = [&](int count) {
    std::vector<float> e, b(static_cast<std::size_t>(count) * e1.size());
    for (int k = 0; k < count; ++k) {
      const std::vector<float> ek = testing::RandomEmission(n, 0.05, 100 + static_cast<uint64_t>(k));
      e.insert(e.end(), ek.begin(), ek.end());
    }
    return MedianSeconds(std::max(3, reps / 3), [&] { (void)solver.SolveBatch(count, e, b); }) / count;
  };
  const double solve_16 = batch(16);
  const double solve_64 = batch(64);
  // Both triangular solves read the whole factor: 2 x bytes per channel.
  const double read_gbps = 2.0 * double(factor_bytes_all) / solve_1 / 1e9;
  const double channel_1 = is_float ? ChannelSolveSeconds<float>(solver, reps) : ChannelSolveSeconds<double>(solver, reps);
  const double pftrs_1 = is_float ? PftrsSeconds<float>(solver, reps) : PftrsSeconds<double>(solver, reps);

  IterativeTotals it[3];
  if (is_float) {
    RunIterative<float>(sys, e1, it);
  } else {
    RunIterative<double>(sys, e1, it);
  }

  Json& j = list.Push(Json());
  j.Set("n", n);
  j.Set("scalar", std::string(engine::ScalarName(scalar)));
  j.Set("channels_factored", rep.num_factors);
  j.Set("generate_s", gen_s);
  j.Set("build_s", build_s);
  j.Set("assembly_s", rep.assembly_s);
  j.Set("factor_s", factor_s);
  j.Set("factor_gflops", factor_gflops);
  j.Set("factor_peak_ratio", factor_gflops / peak);
  j.Set("rows_rescaled", rep.rows_rescaled);
  j.Set("solve_1_ms", solve_1 * 1e3);
  j.Set("solve_16_ms_per_rhs", solve_16 * 1e3);
  j.Set("solve_64_ms_per_rhs", solve_64 * 1e3);
  j.Set("solve_1_read_gbps", read_gbps);
  j.Set("solve_1_read_ratio", read_gbps / machine.read_gbps);
  j.Set("solve_1_channel_ms", channel_1 * 1e3);
  j.Set("pftrs_1_channel_ms", pftrs_1 * 1e3);
  const char* names[3] = {"jacobi", "gauss_seidel", "pcg"};
  for (int k = 0; k < 3; ++k) {
    j.Set(std::string(names[k]) + "_ms", it[k].seconds * 1e3);
    j.Set(std::string(names[k]) + "_iterations", it[k].max_iterations);
    j.Set(std::string(names[k]) + "_converged", it[k].converged);
    j.Set(std::string(names[k]) + "_ratio", it[k].seconds / solve_1);
  }
  j.Set("factor_bytes", factor_bytes);
  j.Set("packed_bytes", packed_bytes);
  j.Set("factor_bytes_over_n2", double(factor_bytes) / (double(n) * n * (is_float ? 4 : 8)));

  std::printf("n = %d, %s, %d channel factors (synthetic closed room, rho 0.7-0.9; generated in %.1f s)\n",
              n, std::string(engine::ScalarName(scalar)).c_str(), rep.num_factors, gen_s);
  std::printf("  factorization   %8.3f s/channel  %7.1f GFLOP/s  = %5.1f%% of peak %s\n", factor_s,
              factor_gflops, 100 * factor_gflops / peak, is_float ? "SGEMM" : "DGEMM");
  std::printf("  solve, 1 request (RGB)   %8.3f ms   factor read %.1f GB/s = %5.1f%% of read bandwidth\n",
              solve_1 * 1e3, read_gbps, 100 * read_gbps / machine.read_gbps);
  std::printf("  solve, batch 16          %8.3f ms/request  (%.2fx of single)\n", solve_16 * 1e3, solve_16 / solve_1);
  std::printf("  solve, batch 64          %8.3f ms/request  (%.2fx of single)\n", solve_64 * 1e3, solve_64 / solve_1);
  std::printf("  one channel: relight %.3f ms vs LAPACK ?pftrs %.3f ms (%.1fx)\n", channel_1 * 1e3,
              pftrs_1 * 1e3, pftrs_1 / channel_1);
  for (int k = 0; k < 3; ++k) {
    std::printf("  %-13s to 1e-6: %8.1f ms, %5d iterations%s  = %6.1fx back-substitution\n",
                names[k], it[k].seconds * 1e3, it[k].max_iterations,
                it[k].converged ? "" : " (NOT CONVERGED)", it[k].seconds / solve_1);
  }
  std::printf("  resident factor %.1f MB/channel = %.4f n^2 scalars (n(n+1)/2 = %.1f MB)\n\n",
              double(factor_bytes) / 1e6, double(factor_bytes) / (double(n) * n * (is_float ? 4 : 8)),
              double(packed_bytes) / 1e6);
}

int Main(int argc, char** argv) {
  const Flags flags = ParseFlags(argc, argv);
  Json json;
  json.Set("version", 1);
  const Machine machine = MeasureMachine(flags, json);
  Json& solver = json.Set("solver", Json::Array());
  for (int n : flags.sizes) {
    for (Scalar s : flags.scalars) RunSolver(n, s, flags, machine, solver);
  }
  json.Set("peak_rss_mb", PeakRssMb());
  if (!flags.json_path.empty()) {
    std::ofstream out(flags.json_path);
    out << json.Dump() << "\n";
    if (!out) {
      std::fprintf(stderr, "relight-bench: cannot write %s\n", flags.json_path.c_str());
      return 1;
    }
    std::printf("wrote %s\n", flags.json_path.c_str());
  }
  return 0;
}

}  // namespace
}  // namespace relight::bench

int main(int argc, char** argv) { return relight::bench::Main(argc, argv); }
