// The cost model of a scene's factorization job: how much memory its
// pipeline needs at its peak and how long each stage takes, as functions of
// the patch count, the orders of the distinct channels' factors and the
// scalar type (docs/scale.md has the model and the measured points).
//
// What it is for: the server derives its patch limit from its memory budget
// (MaxPatchesWithin, instead of a fixed count) and turns each stage's
// progress into an ETA for the whole job (RemainingSeconds), so that a bar
// that is 10% into a stage already says how long the job has left.
//
// Thread safety: pure functions, except MeasureGemmGflops, which runs BLAS
// on all of its threads for a few tens of milliseconds.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "server/engine/radiosity_system.h"

namespace relight::engine {

// What a job builds: n patches, one Cholesky factor per distinct channel
// (factor_orders[k] = its active patches, those with rho > 0), in `scalar`.
struct JobShape {
  int64_t num_patches = 0;
  std::vector<int64_t> factor_orders;
  Scalar scalar = Scalar::kFloat;
};

// The shape of the job of these patches' reflectances (RadiositySystem's
// channel grouping: channels with identical columns share a factor).
JobShape ShapeOf(std::span<const Rgb> reflectance, Scalar scalar);

// Memory at the pipeline's peak, bytes, and what it is made of. The peak is
// at the end of the last channel's assembly: the coupling G (packed lower
// triangle, float), every factor (RFP, n_k (n_k + 1) / 2 scalars) and every
// black-patch coupling (n_k x (n - n_k) scalars), plus a fixed allowance for
// the mesh, Embree and the process (measured: docs/scale.md).
struct PeakMemory {
  uint64_t coupling_bytes = 0;
  uint64_t factor_bytes = 0;  // all factors and black-patch couplings
  uint64_t overhead_bytes = 0;
  uint64_t total() const { return coupling_bytes + factor_bytes + overhead_bytes; }
};
PeakMemory PeakBytes(const JobShape& shape);

// The largest patch count whose peak fits in `budget_bytes` when
// `num_factors` distinct channels each have every patch active (the worst
// case for that many channels): PeakBytes is monotone in n, so this is found
// by bisection. 0 if not even one patch fits.
int64_t MaxPatchesWithin(uint64_t budget_bytes, int num_factors, Scalar scalar);

// "12.3 GB" (1e9 bytes), for messages.
std::string GigabytesText(uint64_t bytes);

// The rates the time model uses. Form-factor pairs per second depend on the
// scene (how many pairs need rays) as much as on the machine: the server
// starts from a prior and learns them from its own jobs; the factorization
// runs at a share of the machine's GEMM rate that grows with the order,
// n / (n + factor_n0), times `factor_correction` (learned the same way).
struct MachineRates {
  double pairs_per_s = 0;             // form-factor pairs per second, all threads
  double gemm_gflops = 0;             // peak GEMM of the job's scalar, all threads
  double factor_n0 = 700;             // efficiency n / (n + n0): 38% at 1000, 92% at 8000
  double factor_correction = 1;       // measured / modelled factorization rate
  double assembly_entries_per_s = 0;  // S entries written per second, all threads
  // Finishing: the emitter-group responses and writing the factor to the
  // cache, per byte of factor (the write dominates).
  double finish_bytes_per_s = 0;

  // Priors for `threads` threads of this machine class (x86-64 with AVX2):
  // conservative values measured on the 2-core development VM.
  static MachineRates Prior(int threads, Scalar scalar);
};

// Predicted seconds of each stage of the job.
struct StagePrediction {
  double form_factors_s = 0;
  // The factoring stage, factor by factor in the order they are built: the
  // assembly of its system, then its Cholesky factorization (whose progress
  // the engine reports as a share of all factors' flops).
  struct Factor {
    double assembly_s = 0, cholesky_s = 0, flops = 0;
  };
  std::vector<Factor> factors;
  double finishing_s = 0;  // responses, and the factor written to the cache

  double factoring_s() const;  // every factor's assembly and factorization
};
StagePrediction PredictStages(const JobShape& shape, const MachineRates& rates);

// Flops of the Cholesky factorization of order n: n^3 / 3.
double CholeskyFlops(int64_t n);

// The stages in order. A client sees kFinishing as FACTORING still (it is
// the end of making the factor servable), but its progress is not reported
// by the engine, so its ETA is the prediction alone.
enum class JobStage { kFormFactors, kFactoring, kFinishing };

// How far a stage is: the fraction done (of the pairs in kFormFactors, of
// the flops in kFactoring) now and at the stage's first progress report, and
// the seconds since the stage started and since that first report.
struct StageProgress {
  double fraction = 0;
  double elapsed_s = 0;
  double first_fraction = 0;
  double since_first_s = 0;
};

// Seconds left until the job is done. The rest of the current stage is the
// predicted rest scaled by the stage's pace since its first progress report
// (the time spent since then over the time predicted between the two
// fractions, which in kFactoring includes the assemblies that report no
// progress; measuring from the first report leaves out the stage's setup,
// such as allocating G and building the BVH). The pace is blended with the
// plain prediction until a tenth of the stage has been done since that
// report. Later stages are predicted. Before any report, and in kFinishing
// (whose progress nobody reports), what is left of the stage is the
// prediction less the time spent, or a tenth of the time spent once the
// prediction is overrun.
double RemainingSeconds(const StagePrediction& prediction, JobStage stage,
                        const StageProgress& progress);

// Best-of-`repeats` GFLOP/s of an m x m x m GEMM (2 m^3 flops) on all BLAS
// threads, in `scalar` (after one warm-up call).
double MeasureGemmGflops(Scalar scalar, int m, int repeats);

// Physical memory of this machine, bytes, or the cgroup's memory limit when
// the process runs under a lower one (containers); 0 if unknown.
uint64_t PhysicalMemoryBytes();

}  // namespace relight::engine
