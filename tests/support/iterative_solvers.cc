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
void GemvTrans(int n, const float* m, const float* x, float* y) {  // y = M^T x
  cblas_sgemv(CblasRowMajor, CblasTrans, n, n, 1.0f, m, n, x, 1, 0.0f, y, 1);
}
void GemvTrans(int n, const double* m, const double* x, double* y) {
  cblas_dgemv(CblasRowMajor, CblasTrans, n, n, 1.0, m, n, x, 1, 0.0, y, 1);
}
float Dot(int n, const float* a, const float* b) { return cblas_sdot(n, a, 1, b, 1); }
double Dot(int n, const double* a, const double* b) { return cblas_ddot(n, a, 1, b, 1); }
void Axpy(int n, float alpha, const float* x, float* y) { cblas_saxpy(n, alpha, x, 1, y, 1); }
void Axpy(int n, double alpha, const double* x, double* y) { cblas_daxpy(n, alpha, x, 1, y, 1); }
int Iamax(int n, const float* x) { return static_cast<int>(cblas_isamax(n, x, 1)); }
int Iamax(int n, const double* x) { return static_cast<int>(cblas_idamax(n, x, 1)); }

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
    res.matrix_passes += 1;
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
    res.matrix_passes += 1;
    if (std::sqrt(r2) / en <= tol) {
      res.relative_residual = RelativeResidual<T>(sys, e, b);
      res.matrix_passes += 1;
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
  IterativeResult res;
  res.matrix_passes = 1;
  double rz = 0;
  for (std::size_t i = 0; i < un; ++i) {
    r[i] = static_cast<T>(sys.d[i] * (double(e[i]) - double(b[i]) + double(mp[i])));
    z[i] = static_cast<T>(double(r[i]) * inv_diag[i]);
    p[i] = z[i];
    rz += double(r[i]) * double(z[i]);
  }
  for (res.iterations = 1; res.iterations <= max_iterations; ++res.iterations) {
    Gemv(n, sys.m.data(), p.data(), mp.data());
    res.matrix_passes += 1;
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
      res.matrix_passes += 1;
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

template <typename T>
ShootingChannel<T> MakeShootingChannel(const engine::RadiosityInput& in, int channel,
                                       ShootingKind kind) {
  ShootingChannel<T> ch;
  ch.kind = kind;
  const int n = in.coupling != nullptr ? in.coupling->n() : 0;
  const auto un = static_cast<std::size_t>(n);
  ch.n = n;
  ch.k.assign(un * un, T(0));
  ch.w.resize(un);
  ch.area_m2.resize(un);
  ch.rho.resize(un);
  ch.absorb.resize(un);
  ch.escape.resize(un);
  double area_sum = 0, rho_area = 0;
  for (std::size_t i = 0; i < un; ++i) {
    ch.area_m2[i] = in.area_m2[i];
    ch.rho[i] = in.reflectance[i][static_cast<std::size_t>(channel)];
    ch.w[i] = kind == ShootingKind::kSouthwell ? 1.0 : ch.area_m2[i];
    area_sum += ch.area_m2[i];
    rho_area += ch.area_m2[i] * ch.rho[i];
  }
  ch.rho_avg = area_sum > 0 ? rho_area / area_sum : 0.0;
  for (int i = 0; i < n; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    T* row = ch.k.data() + ui * un;
    double closure = 0, absorbed = 0;
    for (int j = 0; j < n; ++j) {
      const auto uj = static_cast<std::size_t>(j);
      const double g = in.coupling->get(i, j);  // A_i F_ij = A_j F_ji
      const double f_ij = g / ch.area_m2[ui];
      closure += f_ij;
      absorbed += f_ij * (1.0 - ch.rho[uj]);
      row[j] = static_cast<T>(kind == ShootingKind::kSouthwell ? ch.rho[uj] * g / ch.area_m2[uj]
                                                               : ch.rho[uj] * f_ij);
    }
    ch.absorb[ui] = absorbed;
    ch.escape[ui] = 1.0 - closure;  // unclamped, so the energy balance closes exactly
  }
  return ch;
}

namespace {

// The true residual E + M x - x of radiosity x, through the shooting matrix:
// K_ij = M_ji w_j / w_i, so (M x)_j = (K^T (w x))_j / w_j. Returns its norm.
template <typename T>
double ShootingResidual(const ShootingChannel<T>& ch, std::span<const T> e, std::span<const T> x,
                        std::vector<double>& r) {
  const auto un = static_cast<std::size_t>(ch.n);
  std::vector<T> wx(un), mx(un);
  for (std::size_t j = 0; j < un; ++j) wx[j] = static_cast<T>(ch.w[j] * double(x[j]));
  GemvTrans(ch.n, ch.k.data(), wx.data(), mx.data());
  double r2 = 0;
  r.resize(un);
  for (std::size_t j = 0; j < un; ++j) {
    r[j] = double(e[j]) + double(mx[j]) / ch.w[j] - double(x[j]);
    r2 += r[j] * r[j];
  }
  return std::sqrt(r2);
}

}  // namespace

template <typename T>
ShootingResult<T> SolveShooting(const ShootingChannel<T>& ch, std::span<const T> e, std::span<T> b,
                                const ShootingOptions& o) {
  // The residual estimate is checked every kCheckEvery steps (a pass over n
  // values, as costly as a step); at most kMaxTrueResiduals true residuals
  // (one matrix pass each), so a precision floor above tol ends the solve.
  constexpr int kCheckEvery = 64;
  constexpr int kMaxTrueResiduals = 8;
  const auto t0 = Clock::now();
  const int n = ch.n;
  const auto un = static_cast<std::size_t>(n);
  const bool shows_unshot = ch.kind == ShootingKind::kProgressiveRefinement;
  ShootingResult<T> out;
  std::vector<T> u(un), t(un, T(0)), est(un);
  std::vector<double> power_per_unit(un), r;
  double area_sum = 0;
  for (std::size_t j = 0; j < un; ++j) {
    u[j] = static_cast<T>(double(e[j]) * ch.w[j]);
    power_per_unit[j] = ch.area_m2[j] / ch.w[j];
    out.energy.emitted += ch.area_m2[j] * double(e[j]);
    area_sum += ch.area_m2[j];
  }
  const double en = std::max(Norm(e), 1e-300);
  auto unshot_power = [&] {
    double s = 0;
    for (std::size_t j = 0; j < un; ++j) s += power_per_unit[j] * double(u[j]);
    return s;
  };
  auto estimate = [&](std::vector<T>& dst) {
    dst.resize(un);
    for (std::size_t j = 0; j < un; ++j) {
      dst[j] = static_cast<T>((double(t[j]) + (shows_unshot ? double(u[j]) : 0.0)) / ch.w[j]);
    }
  };
  auto with_ambient = [&](const std::vector<T>& b0, double unshot, std::vector<T>& dst) {
    const double ambient = area_sum > 0 ? unshot / area_sum / (1.0 - ch.rho_avg) : 0.0;
    dst.resize(un);
    for (std::size_t j = 0; j < un; ++j) {
      dst[j] = static_cast<T>(double(b0[j]) + ch.rho[j] * ambient);
    }
  };
  out.snapshots.resize(o.absorbed_targets.size());
  std::size_t next_target = 0;
  int steps = 0;
  auto take_snapshots = [&] {
    while (next_target < o.absorbed_targets.size() &&
           out.energy.absorbed >= o.absorbed_targets[next_target] * out.energy.emitted) {
      ShootingSnapshot<T>& s = out.snapshots[next_target];
      s.reached = true;
      s.steps = steps;
      s.seconds = Since(t0);
      s.energy = out.energy;
      s.energy.unshot = unshot_power();
      estimate(s.b);
      with_ambient(s.b, s.energy.unshot, s.b_ambient);
      ++next_target;
    }
  };
  for (std::size_t k = 0; k < o.absorbed_targets.size(); ++k) {
    out.snapshots[k].absorbed_target = o.absorbed_targets[k];
  }
  take_snapshots();

  IterativeResult& res = out.result;
  const long max_steps = o.max_steps > 0 ? o.max_steps : 1000L * n;
  int true_residuals = 0;
  double true_passes = 0;
  bool residual_known = false;
  while (n > 0 && steps < max_steps) {
    const auto i = static_cast<std::size_t>(Iamax(n, u.data()));
    const double ui = double(u[i]);
    if (ui != 0) {
      const T* row = ch.k.data() + i * un;
      const double delta = ui / (1.0 - double(row[i]));
      t[i] = static_cast<T>(double(t[i]) + delta);
      u[i] = static_cast<T>(ui - delta);  // the axpy adds K_ii delta: u_i ends at 0
      Axpy(n, static_cast<T>(delta), row, u.data());
      const double p = delta * power_per_unit[i];
      out.energy.absorbed += p * ch.absorb[i];
      out.energy.escaped += p * ch.escape[i];
      ++steps;
      take_snapshots();
    }
    if (ui != 0 && steps % kCheckEvery != 0) continue;
    if (o.max_seconds > 0 && Since(t0) > o.max_seconds) break;
    double r2 = 0;
    for (std::size_t j = 0; j < un; ++j) {
      const double rj = double(u[j]) / ch.w[j];
      r2 += rj * rj;
    }
    // Southwell: the residual of its estimate. Progressive refinement: of the
    // shot totals; its estimate's residual is M times it, smaller.
    if (std::sqrt(r2) / en > o.tol) continue;
    estimate(est);
    res.relative_residual = ShootingResidual<T>(ch, e, est, r) / en;
    true_passes += 1;
    residual_known = true;
    if (res.relative_residual <= o.tol) {
      res.converged = true;
      break;
    }
    if (++true_residuals >= kMaxTrueResiduals) break;
    // The recurrence drifted: restart it from the true residual of t.
    for (std::size_t j = 0; j < un; ++j) est[j] = static_cast<T>(double(t[j]) / ch.w[j]);
    ShootingResidual<T>(ch, e, est, r);
    true_passes += 1;
    for (std::size_t j = 0; j < un; ++j) u[j] = static_cast<T>(r[j] * ch.w[j]);
    residual_known = false;
  }
  res.iterations = steps;
  res.seconds = Since(t0);
  res.matrix_passes = true_passes + (n > 0 ? double(steps) / n : 0.0);
  estimate(est);
  std::copy(est.begin(), est.end(), b.begin());
  if (!res.converged || !residual_known) {
    res.relative_residual = n > 0 ? ShootingResidual<T>(ch, e, est, r) / en : 0.0;
    res.converged = res.relative_residual <= o.tol;
  }
  out.energy.unshot = unshot_power();
  with_ambient(est, out.energy.unshot, out.b_ambient);
  return out;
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
                                       double, int);                                             \
  template ShootingChannel<T> MakeShootingChannel<T>(const engine::RadiosityInput&, int,         \
                                                     ShootingKind);                              \
  template ShootingResult<T> SolveShooting<T>(const ShootingChannel<T>&, std::span<const T>,     \
                                              std::span<T>, const ShootingOptions&);
RELIGHT_INSTANTIATE(float)
RELIGHT_INSTANTIATE(double)
#undef RELIGHT_INSTANTIATE

}  // namespace relight::testing
