#include "tests/support/iterative_solvers.h"

#include <cblas.h>

#include <chrono>
#include <cmath>

namespace relight::testing {
namespace {

void Gemv(int n, const float* m, const float* x, float* y) {  // y = M x
  cblas_sgemv(CblasRowMajor, CblasNoTrans, n, n, 1.0f, m, n, x, 1, 0.0f, y, 1);
}
void Gemv(int n, const double* m, const double* x, double* y) {
  cblas_dgemv(CblasRowMajor, CblasNoTrans, n, n, 1.0, m, n, x, 1, 0.0, y, 1);
}
float Dot(int n, const float* a, const float* b) { return cblas_sdot(n, a, 1, b, 1); }
double Dot(int n, const double* a, const double* b) { return cblas_ddot(n, a, 1, b, 1); }

template <typename T>
double Norm(std::span<const T> v) {
  double s = 0;
  for (T x : v) s += double(x) * double(x);
  return std::sqrt(s);
}

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace

template <typename T>
DenseChannel<T> MakeDenseChannel(const engine::RadiosityInput& in, int channel) {
  DenseChannel<T> sys;
  const int n = in.coupling->n();
  sys.n = n;
  sys.m.assign(static_cast<std::size_t>(n) * n, T(0));
  sys.d.resize(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double rho =
        in.reflectance[static_cast<std::size_t>(i)][static_cast<std::size_t>(channel)];
    const double a = in.area_m2[static_cast<std::size_t>(i)];
    sys.d[static_cast<std::size_t>(i)] = rho > 0 ? a / rho : 0.0;
    T* row = sys.m.data() + static_cast<std::size_t>(i) * n;
    for (int j = 0; j < n; ++j) row[j] = static_cast<T>(rho * in.coupling->get(i, j) / a);
  }
  return sys;
}

template <typename T>
double RelativeResidual(const DenseChannel<T>& sys, std::span<const T> e, std::span<const T> b) {
  std::vector<T> mb(static_cast<std::size_t>(sys.n));
  Gemv(sys.n, sys.m.data(), b.data(), mb.data());
  double r2 = 0;
  for (int i = 0; i < sys.n; ++i) {
    const auto u = static_cast<std::size_t>(i);
    const double r = double(e[u]) - double(b[u]) + double(mb[u]);
    r2 += r * r;
  }
  const double en = Norm(e);
  return en > 0 ? std::sqrt(r2) / en : std::sqrt(r2);
}

template <typename T>
IterativeResult SolveJacobi(const DenseChannel<T>& sys, std::span<const T> e, std::span<T> b,
                            double tol, int max_iterations) {
  // B_{k+1} = E + M B_k; the residual of B_k is exactly B_{k+1} - B_k.
  const auto t0 = Clock::now();
  const int n = sys.n;
  const double en = std::max(Norm(e), 1e-300);
  std::vector<T> next(static_cast<std::size_t>(n));
  std::copy(e.begin(), e.end(), b.begin());
  IterativeResult res;
  for (res.iterations = 1; res.iterations <= max_iterations; ++res.iterations) {
    Gemv(n, sys.m.data(), b.data(), next.data());
    double d2 = 0;
    for (int i = 0; i < n; ++i) {
      const auto u = static_cast<std::size_t>(i);
      next[u] += e[u];
      const double d = double(next[u]) - double(b[u]);
      d2 += d * d;
    }
    std::copy(next.begin(), next.end(), b.begin());
    res.relative_residual = std::sqrt(d2) / en;  // residual of the previous iterate
    if (res.relative_residual <= tol) {
      res.converged = true;
      break;
    }
  }
  res.seconds = Since(t0);
  res.relative_residual = RelativeResidual<T>(sys, e, b);
  res.converged = res.relative_residual <= tol;
  return res;
}

template <typename T>
IterativeResult SolveGaussSeidel(const DenseChannel<T>& sys, std::span<const T> e, std::span<T> b,
                                 double tol, int max_iterations) {
  // Sweep rows in order using the newest values: B_i = E_i + sum_j M_ij B_j
  // (M_ii handled in closed form). The in-sweep corrections estimate the
  // residual; a true residual (one gemv, timed) confirms convergence.
  const auto t0 = Clock::now();
  const int n = sys.n;
  const double en = std::max(Norm(e), 1e-300);
  std::copy(e.begin(), e.end(), b.begin());
  IterativeResult res;
  for (res.iterations = 1; res.iterations <= max_iterations; ++res.iterations) {
    double r2 = 0;
    for (int i = 0; i < n; ++i) {
      const auto u = static_cast<std::size_t>(i);
      const T* row = sys.m.data() + u * n;
      const double r = double(e[u]) - double(b[u]) + double(Dot(n, row, b.data()));
      r2 += r * r;
      b[u] = static_cast<T>(double(b[u]) + r / (1.0 - double(row[i])));
    }
    if (std::sqrt(r2) / en <= tol) {
      res.relative_residual = RelativeResidual<T>(sys, e, b);
      if (res.relative_residual <= tol) {
        res.converged = true;
        break;
      }
    }
  }
  res.seconds = Since(t0);
  if (!res.converged) res.relative_residual = RelativeResidual<T>(sys, e, b);
  return res;
}

template <typename T>
IterativeResult SolvePcg(const DenseChannel<T>& sys, std::span<const T> e, std::span<T> b,
                         double tol, int max_iterations) {
  // CG on the SPD form (D - G) B = D E, i.e. A x = D (x - M x), with the
  // Jacobi preconditioner diag(A)_i = D_i (1 - M_ii). Its residual r relates
  // to the original one by r_orig = r / D, which the stopping test uses.
  const auto t0 = Clock::now();
  const int n = sys.n;
  const auto un = static_cast<std::size_t>(n);
  const double en = std::max(Norm(e), 1e-300);
  std::vector<T> r(un), z(un), p(un), q(un), mp(un);
  std::vector<double> inv_diag(un);
  for (std::size_t i = 0; i < un; ++i) {
    inv_diag[i] = 1.0 / (sys.d[i] * (1.0 - double(sys.m[i * un + i])));
  }
  // x0 = E: r0 = D E - A E = D (M E).
  std::copy(e.begin(), e.end(), b.begin());
  Gemv(n, sys.m.data(), b.data(), mp.data());
  double rz = 0;
  for (std::size_t i = 0; i < un; ++i) {
    r[i] = static_cast<T>(sys.d[i] * (double(e[i]) - double(b[i]) + double(mp[i])));
    z[i] = static_cast<T>(double(r[i]) * inv_diag[i]);
    p[i] = z[i];
    rz += double(r[i]) * double(z[i]);
  }
  IterativeResult res;
  for (res.iterations = 1; res.iterations <= max_iterations; ++res.iterations) {
    Gemv(n, sys.m.data(), p.data(), mp.data());
    double pq = 0;
    for (std::size_t i = 0; i < un; ++i) {
      q[i] = static_cast<T>(sys.d[i] * (double(p[i]) - double(mp[i])));
      pq += double(p[i]) * double(q[i]);
    }
    const double alpha = rz / pq;
    double rz_new = 0, orig2 = 0;
    for (std::size_t i = 0; i < un; ++i) {
      b[i] = static_cast<T>(double(b[i]) + alpha * double(p[i]));
      r[i] = static_cast<T>(double(r[i]) - alpha * double(q[i]));
      z[i] = static_cast<T>(double(r[i]) * inv_diag[i]);
      rz_new += double(r[i]) * double(z[i]);
      const double ro = double(r[i]) / sys.d[i];
      orig2 += ro * ro;
    }
    if (std::sqrt(orig2) / en <= tol) {
      // The recurrence drifts from the true residual in finite precision.
      res.relative_residual = RelativeResidual<T>(sys, e, b);
      if (res.relative_residual <= tol) {
        res.converged = true;
        break;
      }
    }
    const double beta = rz_new / rz;
    rz = rz_new;
    for (std::size_t i = 0; i < un; ++i) p[i] = static_cast<T>(double(z[i]) + beta * double(p[i]));
  }
  res.seconds = Since(t0);
  if (!res.converged) res.relative_residual = RelativeResidual<T>(sys, e, b);
  return res;
}

#define RELIGHT_INSTANTIATE(T)                                                                   \
  template DenseChannel<T> MakeDenseChannel<T>(const engine::RadiosityInput&, int);              \
  template double RelativeResidual<T>(const DenseChannel<T>&, std::span<const T>,                \
                                      std::span<const T>);                                       \
  template IterativeResult SolveJacobi<T>(const DenseChannel<T>&, std::span<const T>,            \
                                          std::span<T>, double, int);                            \
  template IterativeResult SolveGaussSeidel<T>(const DenseChannel<T>&, std::span<const T>,       \
                                               std::span<T>, double, int);                       \
  template IterativeResult SolvePcg<T>(const DenseChannel<T>&, std::span<const T>, std::span<T>, \
                                       double, int);
RELIGHT_INSTANTIATE(float)
RELIGHT_INSTANTIATE(double)
#undef RELIGHT_INSTANTIATE

}  // namespace relight::testing
