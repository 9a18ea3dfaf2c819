// The iterative solvers a user would otherwise run on the radiosity system,
// as honest baselines for the benchmark: Jacobi, Gauss-Seidel, and conjugate
// gradients with a Jacobi preconditioner on the symmetric form.
//
// All work on one colour channel of the original system (I - M) B = E with
// M = rho F held dense and row-major (the fastest layout for their matrix-
// vector products, which go through BLAS), and stop when the relative
// residual ||E - (I - M) B|| / ||E|| of the original system is <= tol.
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
  int iterations = 0;
  double seconds = 0;
  double relative_residual = 0;
  bool converged = false;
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

// ||E - (I - M) B|| / ||E||, in double.
template <typename T>
double RelativeResidual(const DenseChannel<T>& sys, std::span<const T> e, std::span<const T> b);

}  // namespace relight::testing
