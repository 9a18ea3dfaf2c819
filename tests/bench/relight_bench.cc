// relight-bench: the project's performance figures, each next to the hardware
// limit or the alternative it should be judged against, measured in the same
// run (this machine is shared and noisy: ratios, not bare times).
//
//   relight-bench [--quick] [--n N[,N...]] [--scalar float|double|both]
//                 [--repeats R] [--json FILE] [--cornell ...] [--storage ...]
//                 [--lighting [--lighting-patches N]] [--baselines]
//                 [--no-grading] [--contact N,FINE]
//
// Sections: machine (BLAS kernel, peak SGEMM/DGEMM, read bandwidth) and
// solver (factorization, single and batched solves, the iterative solvers a
// user would otherwise run); with --baselines those and the shooting methods
// against back-substitution on rooms of three reflectances. The JSON keys
// are documented in docs/benchmark.md and kept stable.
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
#include "tests/bench/baselines_section.h"
#include "tests/bench/contact_section.h"
#include "tests/bench/cornell_section.h"
#include "tests/bench/json_writer.h"
#include "tests/bench/lighting_section.h"
#include "tests/bench/machine.h"
#include "tests/bench/solver_figures.h"
#include "tests/bench/storage_section.h"
#include "tests/support/iterative_solvers.h"
#include "tests/support/synthetic_system.h"

namespace relight::bench {
namespace {

using engine::RadiositySystem;
using engine::Scalar;

struct Flags {
  bool quick = false;
  std::vector<int> sizes;
  std::vector<int> baseline_sizes;  // --baselines: --n, or its own default
  std::vector<int> cornell;         // Cornell box patch counts (--cornell)
  bool cornell_grading = true;      // --no-grading: the Cornell section without contact grading
  std::vector<int> contact;         // --contact N,FINE
  bool storage = false;             // the scene cache section (--storage)
  bool lighting = false;            // the luminaire section (--lighting)
  bool baselines = false;           // the iterative baselines section (--baselines)
  LightingBenchOptions lighting_options;
  StorageBenchOptions storage_options;
  std::vector<Scalar> scalars;
  int repeats = 0;
  std::string json_path;
};

[[noreturn]] void Usage(const char* why) {
  std::fprintf(
      stderr,
      "relight-bench: %s\n"
      "usage: relight-bench [--quick] [--n N[,N...]] [--scalar float|double|both]\n"
      "                     [--repeats R] [--json FILE] [--cornell PATCHES[,...]]\n"
      "  --quick    n = 1000, 2000, float only, fewer repeats (about 20 s)\n"
      "  --n        patch counts (default 1000,2000,4000,8000)\n"
      "  --scalar   factor scalar type(s) (default both; quick: float)\n"
      "  --cornell  the Cornell box pipeline at these patch counts, then the solver figures\n"
      "             on its matrix (without --n: no synthetic section)\n"
      "  --no-grading  the Cornell section's meshes without contact grading (as before it)\n"
      "  --contact N,FINE  the Cornell box's floor 10 mm from the blocks' feet at N patches\n"
      "             and at FINE patches (the references), each without and with contact grading\n"
      "  --storage  the SQLite cache section: 500 MB factor write/read vs the disk, open +\n"
      "             list (without --n: no synthetic section); --storage-dir DIR picks the\n"
      "             disk (default $TMPDIR or /tmp), --storage-mb MB the factor size,\n"
      "             --storage-cache-gb G also opens and lists a cache of G GB (written\n"
      "             first: about a minute for 10)\n"
      "  --lighting the luminaire section: an office of --lighting-patches N (default 8000)\n"
      "             with 48 luminaires from an IES file served over loopback: layout ready,\n"
      "             one moved, relights with 48 circuit levels (without --n: no synthetic\n"
      "             section)\n"
      "  --baselines  Jacobi, Gauss-Seidel, PCG, Southwell and progressive refinement\n"
      "             (95%%/99%% absorbed, 1e-6) against back-substitution on closed rooms of\n"
      "             mean rho 0.5, 0.8, 0.95 at --n (default 2000,4000; quick: 1000; without\n"
      "             --n: no synthetic section)\n"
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
    } else if (a == "--storage") {
      f.storage = true;
    } else if (a == "--lighting") {
      f.lighting = true;
    } else if (a == "--baselines") {
      f.baselines = true;
    } else if (a == "--lighting-patches") {
      f.lighting_options.patches = std::atoi(value().c_str());
      if (f.lighting_options.patches <= 0) Usage("bad --lighting-patches value");
    } else if (a == "--storage-dir") {
      f.storage_options.dir = value();
    } else if (a == "--storage-cache-gb") {
      f.storage_options.cache_gb = std::atof(value().c_str());
      if (!(f.storage_options.cache_gb > 0)) Usage("bad --storage-cache-gb value");
    } else if (a == "--storage-mb") {
      f.storage_options.factor_bytes = std::atoll(value().c_str()) * 1'000'000;
      if (f.storage_options.factor_bytes <= 0) Usage("bad --storage-mb value");
    } else if (a == "--no-grading") {
      f.cornell_grading = false;
    } else if (a == "--n" || a == "--cornell" || a == "--contact") {
      std::string list = value();
      for (std::size_t pos = 0; pos <= list.size();) {
        const std::size_t comma = std::min(list.find(',', pos), list.size());
        const int n = std::atoi(list.substr(pos, comma - pos).c_str());
        if (n <= 0) Usage(("bad " + a + " value: " + list).c_str());
        (a == "--n" ? f.sizes : a == "--cornell" ? f.cornell : f.contact).push_back(n);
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
  if (f.baselines) {
    f.baseline_sizes = !f.sizes.empty() ? f.sizes
                       : f.quick        ? std::vector<int>{1000}
                                        : std::vector<int>{2000, 4000};
  }
  if (!f.contact.empty() && f.contact.size() != 2) Usage("--contact takes two counts: N,FINE");
  if (f.sizes.empty() && f.cornell.empty() && f.contact.empty() && !f.storage && !f.lighting &&
      !f.baselines) {
    f.sizes = f.quick ? std::vector<int>{1000, 2000} : std::vector<int>{1000, 2000, 4000, 8000};
  }
  if (scalar.empty()) scalar = f.quick ? "float" : "both";
  if (scalar == "float" || scalar == "both") f.scalars.push_back(Scalar::kFloat);
  if (scalar == "double" || scalar == "both") f.scalars.push_back(Scalar::kDouble);
  if (f.scalars.empty()) Usage(("bad --scalar value: " + scalar).c_str());
  if (f.repeats <= 0) f.repeats = f.quick ? 5 : 15;
  return f;
}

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
  j.Set("openblas_coretype_env",
        std::getenv("OPENBLAS_CORETYPE") ? std::getenv("OPENBLAS_CORETYPE") : "");
  j.Set("sgemm_gflops", m.sgemm_gflops);
  j.Set("dgemm_gflops", m.dgemm_gflops);
  j.Set("read_gbps", m.read_gbps);
  j.Set("read_gbps_1thread", m.read_gbps_1thread);
  std::printf("machine: BLAS kernel %s (OPENBLAS_CORETYPE=%s), %d BLAS threads\n",
              m.blas_core.c_str(),
              std::getenv("OPENBLAS_CORETYPE") ? std::getenv("OPENBLAS_CORETYPE") : "unset",
              m.blas_threads);
  std::printf("  peak SGEMM %.1f GFLOP/s, DGEMM %.1f GFLOP/s (n = %d)\n", m.sgemm_gflops,
              m.dgemm_gflops, gemm_n);
  std::printf("  read bandwidth %.1f GB/s (all threads), %.1f GB/s (one thread)\n\n", m.read_gbps,
              m.read_gbps_1thread);
  return m;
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
  Json& j = list.Push(Json());
  j.Set("generate_s", gen_s);
  char label[128];
  std::snprintf(label, sizeof(label), "synthetic closed room, rho 0.7-0.9; generated in %.1f s",
                gen_s);
  const Status s = MeasureSolver(sys.input(), scalar, flags.repeats, machine, label, j);
  if (!s.ok()) {
    std::fprintf(stderr, "n = %d: %s\n", n, s.ToString().c_str());
    std::exit(1);
  }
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
  if (!flags.cornell.empty()) {
    RunCornellSection(flags.cornell, flags.cornell_grading, flags.repeats, machine, json);
  }
  if (!flags.contact.empty()) RunContactSection(flags.contact[0], flags.contact[1], json);
  if (flags.storage) RunStorageSection(flags.storage_options, json);
  if (flags.lighting) RunLightingSection(flags.lighting_options, machine, json);
  if (flags.baselines) {
    RunBaselinesSection({.sizes = flags.baseline_sizes,
                         .scalars = flags.scalars,
                         .repeats = flags.repeats,
                         .max_seconds_per_channel = flags.quick ? 10.0 : 30.0},
                        machine, json);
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
