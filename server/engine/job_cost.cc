#include "server/engine/job_cost.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <string>

#include "server/engine/blas.h"
#include "server/engine/huge_buffer.h"
#include "server/engine/symmetric_coupling.h"

namespace relight::engine {
namespace {

// Fixed allowance of the pipeline besides G and the factors: the process,
// the mesh, Embree's BVH and per-thread scratch (measured below 200 MiB at
// 30,000 patches; docs/scale.md).
constexpr uint64_t kOverheadBytes = uint64_t{256} << 20;
// Per patch: the mesh, the vertex map, the responses of a few groups.
constexpr uint64_t kPerPatchBytes = 2048;

uint64_t ScalarBytes(Scalar s) { return s == Scalar::kFloat ? 4 : 8; }

template <typename T>
double GemmSeconds(int m, int repeats) {
  const std::size_t size = static_cast<std::size_t>(m) * static_cast<std::size_t>(m);
  HugeBuffer<T> a(size), b(size), c(size);
  for (std::size_t i = 0; i < size; ++i) {
    a[i] = T(1) + T(i % 7) * T(0.01);
    b[i] = T(1) - T(i % 5) * T(0.01);
    c[i] = T(0);
  }
  auto gemm = [&] {
    blas::Ops<T>::gemm('N', 'N', m, m, m, T(1), a.data(), m, b.data(), m, T(0), c.data(), m);
  };
  gemm();  // warm-up: threads, pages
  double best = 1e30;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    gemm();
    best = std::min(best,
                    std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return best;
}

}  // namespace

JobShape ShapeOf(std::span<const Rgb> reflectance, Scalar scalar) {
  JobShape shape;
  shape.num_patches = static_cast<int64_t>(reflectance.size());
  shape.scalar = scalar;
  for (int c : GroupChannels(reflectance).representative) {
    int64_t active = 0;
    for (const Rgb& rho : reflectance) active += rho[static_cast<std::size_t>(c)] > 0;
    shape.factor_orders.push_back(active);
  }
  return shape;
}

PeakMemory PeakBytes(const JobShape& shape) {
  const auto n = static_cast<uint64_t>(std::max<int64_t>(0, shape.num_patches));
  PeakMemory m;
  m.coupling_bytes = SymmetricCoupling::PackedSize(static_cast<int>(n)) * sizeof(float);
  const uint64_t s = ScalarBytes(shape.scalar);
  for (int64_t order : shape.factor_orders) {
    const auto k = static_cast<uint64_t>(std::clamp<int64_t>(order, 0, shape.num_patches));
    m.factor_bytes += (k * (k + 1) / 2 + k * (n - k)) * s;
  }
  m.overhead_bytes = kOverheadBytes + n * kPerPatchBytes;
  return m;
}

int64_t MaxPatchesWithin(uint64_t budget_bytes, int num_factors, Scalar scalar) {
  auto fits = [&](int64_t n) {
    JobShape shape{n, std::vector<int64_t>(static_cast<std::size_t>(num_factors), n), scalar};
    return PeakBytes(shape).total() <= budget_bytes;
  };
  if (!fits(1)) return 0;
  int64_t lo = 1, hi = 2;
  while (fits(hi) && hi < (int64_t{1} << 31)) {
    lo = hi;
    hi *= 2;
  }
  if (fits(hi)) return hi;
  while (hi - lo > 1) {  // fits(lo) && !fits(hi)
    const int64_t mid = lo + (hi - lo) / 2;
    (fits(mid) ? lo : hi) = mid;
  }
  return lo;
}

std::string GigabytesText(uint64_t bytes) {
  char text[32];
  std::snprintf(text, sizeof text, "%.1f GB", static_cast<double>(bytes) / 1e9);
  return text;
}

MachineRates MachineRates::Prior(int threads, Scalar scalar) {
  const double t = std::max(1, threads);
  MachineRates r;
  // Cornell box at 2000-30,000 patches: 2.5-5.7 million pairs/s per core.
  r.pairs_per_s = 4e6 * t;
  // Haswell-class AVX2 FMA core: about 100 single / 50 double GFLOP/s.
  r.gemm_gflops = (scalar == Scalar::kFloat ? 100.0 : 50.0) * t;
  r.assembly_entries_per_s = 2e8 * t;
  // SQLite with synchronous=FULL on a virtual disk: 0.4-0.9 GB of factors
  // were written at 0.7-0.9 GB/s, 15 GB (50,000 patches, the page cache
  // squeezed by the factors themselves) at 0.56 GB/s.
  r.finish_bytes_per_s = 5.5e8;
  return r;
}

double CholeskyFlops(int64_t n) {
  const double d = static_cast<double>(n);
  return d * d * d / 3;
}

double StagePrediction::factoring_s() const {
  double s = 0;
  for (const Factor& f : factors) s += f.assembly_s + f.cholesky_s;
  return s;
}

StagePrediction PredictStages(const JobShape& shape, const MachineRates& rates) {
  StagePrediction p;
  const double n = static_cast<double>(shape.num_patches);
  if (rates.pairs_per_s > 0) p.form_factors_s = n * (n - 1) / 2 / rates.pairs_per_s;
  for (int64_t order : shape.factor_orders) {
    StagePrediction::Factor f;
    const double k = static_cast<double>(order);
    f.flops = CholeskyFlops(order);
    if (rates.assembly_entries_per_s > 0)
      f.assembly_s = n * (n + 1) / 2 / rates.assembly_entries_per_s;
    const double efficiency = k / (k + rates.factor_n0) * rates.factor_correction;
    if (rates.gemm_gflops > 0 && efficiency > 0) {
      f.cholesky_s = f.flops / (rates.gemm_gflops * 1e9 * efficiency);
    }
    p.factors.push_back(f);
  }
  if (rates.finish_bytes_per_s > 0) {
    p.finishing_s = static_cast<double>(PeakBytes(shape).factor_bytes) / rates.finish_bytes_per_s;
  }
  return p;
}

namespace {

// The predicted seconds from the start of the factoring stage until the
// factorizations' flops are `fraction` done.
double PredictedFactoringAt(const StagePrediction& p, double fraction) {
  double total_flops = 0;
  for (const StagePrediction::Factor& f : p.factors) total_flops += f.flops;
  double flops = fraction * total_flops, t = 0;
  for (const StagePrediction::Factor& f : p.factors) {
    t += f.assembly_s;
    if (flops <= f.flops) return t + (f.flops > 0 ? f.cholesky_s * flops / f.flops : 0);
    flops -= f.flops;
    t += f.cholesky_s;
  }
  return t;
}

}  // namespace

double RemainingSeconds(const StagePrediction& prediction, JobStage stage,
                        const StageProgress& progress) {
  const double elapsed = std::max(0.0, progress.elapsed_s);
  auto unreported = [elapsed](double predicted) {
    return std::max(predicted - elapsed, 0.1 * elapsed);
  };
  if (stage == JobStage::kFinishing) return unreported(prediction.finishing_s);
  const bool ff = stage == JobStage::kFormFactors;
  const double total = ff ? prediction.form_factors_s : prediction.factoring_s();
  auto at = [&](double f) {
    f = std::clamp(f, 0.0, 1.0);
    return ff ? f * total : PredictedFactoringAt(prediction, f);
  };
  const double f = std::clamp(progress.fraction, 0.0, 1.0);
  double rest = 0;
  if (f == 0) {
    rest = unreported(total);
  } else {
    const double predicted_rest = total - at(f);
    const double predicted_span = at(f) - at(progress.first_fraction);
    double pace = 1;  // measured over predicted time
    double w = 0;
    if (predicted_span > 0 && progress.since_first_s > 0) {
      pace = progress.since_first_s / predicted_span;
      w = std::min(1.0, (f - progress.first_fraction) / 0.1);
    }
    rest = (w * pace + (1 - w)) * predicted_rest;
  }
  if (ff) rest += prediction.factoring_s();
  return std::max(0.0, rest) + prediction.finishing_s;
}

double MeasureGemmGflops(Scalar scalar, int m, int repeats) {
  const double s = scalar == Scalar::kFloat ? GemmSeconds<float>(m, std::max(1, repeats))
                                            : GemmSeconds<double>(m, std::max(1, repeats));
  return 2.0 * m * double(m) * m / s / 1e9;
}

uint64_t PhysicalMemoryBytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  uint64_t bytes = pages > 0 && page > 0 ? static_cast<uint64_t>(pages) * page : 0;
  // cgroup v2, then v1: "max" (or a huge number) means no limit.
  for (const char* path :
       {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"}) {
    std::ifstream in(path);
    std::string text;
    if (!(in >> text) || text == "max") continue;
    try {
      const uint64_t limit = std::stoull(text);
      if (limit > 0 && (bytes == 0 || limit < bytes)) bytes = limit;
    } catch (const std::exception&) {  // not a number: ignore the file
    }
    break;
  }
  return bytes;
}

}  // namespace relight::engine
