// The iterative solvers a user would otherwise run on the radiosity system,
// as honest baselines for the benchmark: Jacobi, Gauss-Seidel, conjugate
// gradients with a Jacobi preconditioner on the symmetric form, Southwell
// relaxation and progressive-refinement radiosity (Cohen et al. 1988).
//
// All work on one colour channel of the original system (I - M) B = E with
// M = rho F held dense (row-major M for the first three, the matrix-vector
// products going through BLAS; a "shooting" matrix whose row i is what one
// relaxation of patch i changes, for the last two), and stop when the
// relative residual ||E - (I - M) B|| / ||E|| of the original system is
// <= tol, confirmed with a true residual. Not thread-safe per result buffer;
// the channels are read-only and may be shared.
#pragma once

#include <span>
#include <vector>

#include "server/engine/radiosity_system.h"

namespace relight::testing {

template <typename T>
struct DenseChannel {
  int n = 0;
  std::vector<T> m;       // M = rho F, n x n row-major
  std::vector<double> d;  // D_i = A_i / rho_i (PCG's symmetric form)
};

// REQUIRES: input valid; for PCG every rho in `channel` > 0.
template <typename T>
DenseChannel<T> MakeDenseChannel(const engine::RadiosityInput& input, int channel);

struct IterativeResult {
  int iterations = 0;  // sweeps (Jacobi, Gauss-Seidel, PCG) or relaxation steps (shooting)
  double seconds = 0;
  double relative_residual = 0;
  bool converged = false;
  // Full reads of the n x n matrix inside the timed part (one per matrix-
  // vector product or sweep, true residuals included): with n^2 x sizeof(T)
  // bytes each, the achieved read bandwidth. Shooting methods read one row
  // per step and count n steps as one pass.
  double matrix_passes = 0;
};

template <typename T>
IterativeResult SolveJacobi(const DenseChannel<T>& sys, std::span<const T> e, std::span<T> b,
                            double tol, int max_iterations);
template <typename T>
IterativeResult SolveGaussSeidel(const DenseChannel<T>& sys, std::span<const T> e, std::span<T> b,
                                 double tol, int max_iterations);
template <typename T>
IterativeResult SolvePcg(const DenseChannel<T>& sys, std::span<const T> e, std::span<T> b,
                         double tol, int max_iterations);

// Southwell relaxation and progressive refinement are one algorithm (Gortler,
// Cohen and Slusallek 1993, "Radiosity and relaxation methods"): a state of
// shot totals t and a residual ("unshot") u; relaxing patch i moves
// delta = u_i / (1 - M_ii) from u_i into t_i and adds delta x (what i sends
// to every j) to u, after which u_i = 0. They differ in units, choice and
// estimate:
//   kSouthwell: radiosity units (u = r = E + M t - t, the residual of B = t);
//     relaxes the patch of largest |r_i| (the classic rule, the same norm as
//     the stopping test); estimate B = t.
//   kProgressiveRefinement: power units (u_i = A_i dB_i, the unshot power);
//     shoots the patch of largest unshot power |A_i dB_i| (Cohen et al.);
//     estimate B = t + dB (every patch shows what it received), whose
//     residual is M dB, one bounce smaller than Southwell's; plus, for
//     display, Cohen's ambient term (ShootingSnapshot::b_ambient).
// Both read one row of the channel's matrix per step. Here the form factors
// are precomputed, which is the best case for progressive refinement (a
// lighting program computes each shooter's row by hemicube or rays as it
// goes).
enum class ShootingKind { kSouthwell, kProgressiveRefinement };

template <typename T>
struct ShootingChannel {
  ShootingKind kind = ShootingKind::kSouthwell;
  int n = 0;
  // Row i: the change of u per unit relaxed at i. Southwell: K_ij = M_ji =
  // rho_j F_ji. Progressive refinement: K_ij = rho_j F_ij (power i sends to j
  // that j reflects). n x n row-major.
  std::vector<T> k;
  std::vector<double> w;        // r_j = u_j / w_j: 1 (Southwell) or A_j (power)
  std::vector<double> area_m2;  // A_j
  std::vector<double> rho;      // rho_j of this channel
  std::vector<double> absorb;   // sum_j F_ij (1 - rho_j): fraction of i's shot absorbed
  std::vector<double> escape;   // 1 - sum_j F_ij: fraction that leaves (0 when closed)
  double rho_avg = 0;           // area-weighted mean reflectance (the ambient term's)
};

// REQUIRES: input valid (rho = 0 allowed).
template <typename T>
ShootingChannel<T> MakeShootingChannel(const engine::RadiosityInput& input, int channel,
                                       ShootingKind kind);

struct ShootingOptions {
  double tol = 1e-6;       // relative residual of the estimate, as for the others
  long max_steps = 0;      // 0: 1000 n
  double max_seconds = 0;  // 0: no time cap
  // Snapshots of the estimate when the absorbed fraction first reaches each
  // target (ascending), e.g. {0.95, 0.99}.
  std::vector<double> absorbed_targets;
};

// Energy bookkeeping of a shooting state, in W (per channel). Every relaxed
// delta (as power) is absorbed where it lands, reflected back into u, or
// escapes: emitted = absorbed + unshot + escaped at every step.
//   absorbed: sum over relaxations of power_i x absorb_i. It equals
//     sum_j A_j (1 - rho_j) H_j, H_j = sum_i F_ji t_i the irradiance received
//     so far, = sum_j A_j (1 - rho_j) (B_j - E_j) / rho_j for rho_j > 0 with
//     progressive refinement's estimate B (before the ambient term).
//   absorbed_fraction = absorbed / emitted, emitted = sum_j A_j E_j. In a
//     closed room everything emitted is eventually absorbed, so this is the
//     fraction of the eventual total; an open room never reaches 1.
struct ShootingEnergy {
  double emitted = 0, absorbed = 0, unshot = 0, escaped = 0;
  double absorbed_fraction() const { return emitted > 0 ? absorbed / emitted : 1.0; }
};

template <typename T>
struct ShootingSnapshot {
  double absorbed_target = 0;
  bool reached = false;
  int steps = 0;
  double seconds = 0;  // since the start of the solve
  ShootingEnergy energy;
  std::vector<T> b;  // the method's estimate
  // b + rho_j x ambient, ambient = sum_j (unshot power_j) / sum_j A_j /
  // (1 - rho_avg): Cohen et al.'s estimate of the radiosity still to come,
  // spread evenly (the area-weighted unshot radiosity times the
  // interreflection factor 1 + rho_avg + rho_avg^2 + ...).
  std::vector<T> b_ambient;
};

template <typename T>
struct ShootingResult {
  IterativeResult result;  // iterations = relaxation steps; b = final estimate
  ShootingEnergy energy;   // at the end
  std::vector<T> b_ambient;
  std::vector<ShootingSnapshot<T>> snapshots;  // one per target, in order
};

// REQUIRES: e.size() == b.size() == channel.n; e >= 0 for the absorbed
// fractions to mean what they say.
template <typename T>
ShootingResult<T> SolveShooting(const ShootingChannel<T>& channel, std::span<const T> e,
                                std::span<T> b, const ShootingOptions& options);

// ||E - (I - M) B|| / ||E||, in double.
template <typename T>
double RelativeResidual(const DenseChannel<T>& sys, std::span<const T> e, std::span<const T> b);

}  // namespace relight::testing
