#include "server/engine/radiosity_system.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <new>
#include <sstream>
#include <tuple>

#include "server/common/check.h"
#include "server/engine/blas.h"
#include "server/engine/job_cost.h"
#include "server/engine/multi_rhs.h"
#include "server/engine/parallel.h"
#include "server/engine/system_assembly.h"

namespace relight::engine {
namespace {

constexpr const char* kChannelNames[kNumChannels] = {"red", "green", "blue"};

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::string Num(double v) {
  std::ostringstream out;
  out.precision(9);
  out << v;
  return out.str();
}

Status ValidatePatches(const RadiosityInput& in) {
  RELIGHT_RETURN_IF_ERROR(ValidatePatchInputs(in.area_m2, in.reflectance));
  const std::size_t n = in.area_m2.size();
  if (in.coupling != nullptr && static_cast<std::size_t>(in.coupling->n()) != n) {
    return InvalidArgumentError("coupling is " + std::to_string(in.coupling->n()) + " x " +
                                std::to_string(in.coupling->n()) + ", expected " +
                                std::to_string(n) + " patches");
  }
  if (in.coupling == nullptr) {
    for (std::size_t i = 0; i < n; ++i) {
      for (int c = 0; c < kNumChannels; ++c) {
        if (in.reflectance[i][static_cast<std::size_t>(c)] > 0) {
          return InvalidArgumentError("coupling matrix is missing (patch " + std::to_string(i) +
                                      " reflects, so the scene is not black everywhere)");
        }
      }
    }
  }
  return OkStatus();
}

// One pass over packed G: checks every entry and returns the symmetric
// rescale s_i = min(1, A_i / rowsum_i) that keeps every row sum <= A_i.
StatusOr<std::vector<double>> RowRescale(const RadiosityInput& in, AssemblyReport& report) {
  const int n = static_cast<int>(in.area_m2.size());
  if (in.coupling == nullptr) return std::vector<double>(static_cast<std::size_t>(n), 1.0);
  std::vector<double> rowsum(static_cast<std::size_t>(n), 0.0);
  for (int i = 0; i < n; ++i) {
    const std::span<const float> row = in.coupling->row(i);
    double own = 0;
    for (int j = 0; j <= i; ++j) {
      const float g = row[static_cast<std::size_t>(j)];
      if (!CouplingEntryValid(g)) return InvalidCouplingEntry(i, j, g);
      own += g;
      if (j < i) rowsum[static_cast<std::size_t>(j)] += g;
    }
    rowsum[static_cast<std::size_t>(i)] += own;
  }
  return RescaleFromRowSums(in.area_m2, rowsum, report);
}

// Grow-only per-thread scratch, so steady-state solves never fault in fresh
// pages (which costs far more than the solve at these sizes).
// Slot 0: the black patches' emission; slot 1 + k: factor k's block.
template <typename T>
T* Scratch(int slot, std::size_t size) {
  thread_local HugeBuffer<T> buffers[1 + kNumChannels];
  HugeBuffer<T>& buf = buffers[slot];
  if (buf.size() < size) buf = HugeBuffer<T>(std::max(size, buf.size() * 2));
  return buf.data();
}

}  // namespace

std::string_view ScalarName(Scalar s) { return s == Scalar::kFloat ? "float" : "double"; }

std::string AssemblyReport::ToString() const {
  std::ostringstream out;
  out << num_factors << " factor(s), channels ->";
  for (int c = 0; c < kNumChannels; ++c) out << ' ' << channel_factor[static_cast<std::size_t>(c)];
  out << ", active patches";
  for (int a : factor_active_patches) out << ' ' << a;
  out << ", rows rescaled " << rows_rescaled;
  if (rows_rescaled > 0)
    out << " (max excess " << max_row_excess << " at patch " << max_excess_patch << ")";
  out << ", assembly " << assembly_s << " s, factorization " << factor_s << " s";
  return out.str();
}

template <typename T>
class SystemBuilder {
 public:
  SystemBuilder(const RadiosityInput& in, const std::vector<double>& scale)
      : in_(in), scale_(scale), n_(static_cast<int>(in.area_m2.size())) {}

  // Assembles S = I - K and C for channel c (see the header) into a new
  // ChannelSystem; does not factor it.
  ChannelSystem<T> Assemble(int c) const {
    ChannelSystem<T> sys;
    const ChannelPartition part = PartitionChannel(in_.area_m2, in_.reflectance, c);
    sys.active = part.active;
    sys.passive = part.passive;
    sys.sqrt_d.assign(part.sqrt_d.begin(), part.sqrt_d.end());
    const std::vector<int32_t>& amap = part.active_of;
    const std::vector<int32_t>& pmap = part.passive_of;
    const std::vector<double>& inv_sqrt_d = part.inv_sqrt_d;
    const int na = static_cast<int>(sys.active.size());
    const std::size_t np = sys.passive.size();
    sys.factor = RfpCholesky<T>(na);
    sys.passive_coupling = HugeBuffer<T>(static_cast<std::size_t>(na) * np);
    T* cp = sys.passive_coupling.data();
    RfpCholesky<T>& s = sys.factor;
    if (na == 0) return sys;  // black everywhere: B = E, nothing couples (coupling may be null)
    // Each (i, j) pair is visited once, by row max(i, j); every S and C entry
    // is written by exactly one row, so rows run in parallel without locks.
    ParallelFor(0, n_, 64, [&](int i0, int i1) {
      for (int i = i0; i < i1; ++i) {
        const std::span<const float> row = in_.coupling->row(i);
        const double si = scale_[static_cast<std::size_t>(i)];
        const int32_t ai = amap[static_cast<std::size_t>(i)];
        const double wi = inv_sqrt_d[static_cast<std::size_t>(i)];
        for (int j = 0; j <= i; ++j) {
          const double g = RescaledCoupling(row[static_cast<std::size_t>(j)], si,
                                            scale_[static_cast<std::size_t>(j)]);
          const int32_t aj = amap[static_cast<std::size_t>(j)];
          if (ai >= 0 && aj >= 0) {
            s.Set(ai, aj,
                  static_cast<T>(
                      SystemEntry(i == j, g, wi, inv_sqrt_d[static_cast<std::size_t>(j)])));
          } else if (ai >= 0) {  // j passive
            cp[static_cast<std::size_t>(ai) +
               static_cast<std::size_t>(pmap[static_cast<std::size_t>(j)]) * na] =
                static_cast<T>(PassiveCouplingEntry(g, wi));
          } else if (aj >= 0) {  // i passive
            cp[static_cast<std::size_t>(aj) +
               static_cast<std::size_t>(pmap[static_cast<std::size_t>(i)]) * na] =
                static_cast<T>(PassiveCouplingEntry(g, inv_sqrt_d[static_cast<std::size_t>(j)]));
          }
        }
      }
    });
    return sys;
  }

 private:
  const RadiosityInput& in_;
  const std::vector<double>& scale_;
  int n_;
};

ChannelGrouping GroupChannels(std::span<const Rgb> reflectance) {
  ChannelGrouping g;
  for (int c = 0; c < kNumChannels; ++c) {
    int match = -1;
    for (std::size_t k = 0; k < g.representative.size() && match < 0; ++k) {
      const int r = g.representative[k];
      bool same = true;
      for (const Rgb& rho : reflectance) {
        if (rho[static_cast<std::size_t>(c)] != rho[static_cast<std::size_t>(r)]) {
          same = false;
          break;
        }
      }
      if (same) match = static_cast<int>(k);
    }
    if (match < 0) {
      match = static_cast<int>(g.representative.size());
      g.representative.push_back(c);
    }
    g.channel_factor[static_cast<std::size_t>(c)] = match;
  }
  return g;
}

StatusOr<RadiositySystem> RadiositySystem::Build(const RadiosityInput& input,
                                                 const SolverOptions& options,
                                                 const JobHooks& hooks) {
  RELIGHT_RETURN_IF_ERROR(ValidatePatches(input));
  RadiositySystem out;
  out.num_patches_ = static_cast<int>(input.area_m2.size());
  out.scalar_ = options.scalar;
  AssemblyReport& report = out.report_;
  RELIGHT_ASSIGN_OR_RETURN(std::vector<double> scale, RowRescale(input, report));

  const ChannelGrouping grouping = GroupChannels(input.reflectance);
  const std::vector<int>& representative = grouping.representative;
  report.channel_factor = grouping.channel_factor;
  report.num_factors = static_cast<int>(representative.size());

  auto build = [&](auto tag) -> Status {
    using T = decltype(tag);
    std::vector<ChannelSystem<T>> systems;
    SystemBuilder<T> builder(input, scale);
    const int nf = report.num_factors;
    // Progress is the share of all factorizations' flops done (na^3 / 3 each).
    struct {
      std::vector<double> of, before;
      double total = 0;
    } flops;
    for (int c : representative) {
      int64_t na = 0;
      for (const Rgb& rho : input.reflectance) na += rho[static_cast<std::size_t>(c)] > 0;
      flops.before.push_back(flops.total);
      flops.of.push_back(CholeskyFlops(na));
      flops.total += flops.of.back();
    }
    if (flops.total == 0) flops.total = 1;  // nothing reflects: no factorization runs
    for (int k = 0; k < nf; ++k) {
      const int c = representative[static_cast<std::size_t>(k)];
      auto t0 = std::chrono::steady_clock::now();
      ChannelSystem<T> sys = builder.Assemble(c);
      report.assembly_s += SecondsSince(t0);
      if (k + 1 == nf && input.coupling_done) input.coupling_done();
      report.factor_active_patches.push_back(static_cast<int>(sys.active.size()));
      JobHooks sub;
      sub.cancel = hooks.cancel;
      if (hooks.progress) {
        sub.progress = [&hooks, &flops, k](double f) {
          hooks.progress((flops.before[static_cast<std::size_t>(k)] +
                          f * flops.of[static_cast<std::size_t>(k)]) /
                         flops.total);
        };
      }
      t0 = std::chrono::steady_clock::now();
      int failed_row = -1;
      Status st = sys.factor.Factorize(sub, &failed_row);
      report.factor_s += SecondsSince(t0);
      if (!st.ok()) {
        std::string where = "channel " + std::string(kChannelNames[c]);
        if (failed_row >= 0 && static_cast<std::size_t>(failed_row) < sys.active.size()) {
          where += ", patch " + std::to_string(sys.active[static_cast<std::size_t>(failed_row)]);
        }
        return st.WithContext(where);
      }
      systems.push_back(std::move(sys));
    }
    out.systems_ = std::move(systems);
    return OkStatus();
  };
  try {
    RELIGHT_RETURN_IF_ERROR(options.scalar == Scalar::kFloat ? build(float{}) : build(double{}));
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("out of memory assembling the system of " +
                                  std::to_string(out.num_patches_) + " patches");
  }
  return out;
}

template <typename T>
StatusOr<RadiositySystem> RadiositySystem::FromParts(int num_patches, AssemblyReport report,
                                                     std::vector<ChannelSystem<T>> systems) {
  auto bad = [](const std::string& what) {
    return DataLossError("inconsistent radiosity system: " + what);
  };
  if (num_patches < 0) return bad("negative patch count");
  if (report.num_factors != static_cast<int>(systems.size()) || systems.empty() ||
      systems.size() > static_cast<std::size_t>(kNumChannels)) {
    return bad(std::to_string(systems.size()) + " factors, report says " +
               std::to_string(report.num_factors));
  }
  for (int c = 0; c < kNumChannels; ++c) {
    const int k = report.channel_factor[static_cast<std::size_t>(c)];
    if (k < 0 || k >= report.num_factors)
      return bad("channel " + std::to_string(c) + " maps to factor " + std::to_string(k));
  }
  report.factor_active_patches.clear();
  for (std::size_t k = 0; k < systems.size(); ++k) {
    const ChannelSystem<T>& sys = systems[k];
    const std::string f = "factor " + std::to_string(k) + ": ";
    const std::size_t na = sys.active.size(), np = sys.passive.size();
    if (na + np != static_cast<std::size_t>(num_patches)) {
      return bad(f + std::to_string(na) + " active + " + std::to_string(np) +
                 " passive patches != " + std::to_string(num_patches));
    }
    std::vector<char> seen(static_cast<std::size_t>(num_patches), 0);
    for (const std::vector<int32_t>* list : {&sys.active, &sys.passive}) {
      for (std::size_t i = 0; i < list->size(); ++i) {
        const int32_t p = (*list)[i];
        if (p < 0 || p >= num_patches || seen[static_cast<std::size_t>(p)] ||
            (i > 0 && (*list)[i - 1] >= p)) {
          return bad(f + "patch lists are not an ascending partition (patch " + std::to_string(p) +
                     ")");
        }
        seen[static_cast<std::size_t>(p)] = 1;
      }
    }
    if (sys.sqrt_d.size() != na)
      return bad(f + "scaling vector has " + std::to_string(sys.sqrt_d.size()) +
                 " entries, expected " + std::to_string(na));
    for (T d : sys.sqrt_d) {
      if (!(d > T(0)) || !std::isfinite(d))
        return bad(f + "scaling entry " + Num(double(d)) + " is not positive and finite");
    }
    if (sys.passive_coupling.size() != na * np)
      return bad(f + "passive coupling has " + std::to_string(sys.passive_coupling.size()) +
                 " entries, expected " + std::to_string(na * np));
    if (sys.factor.n() != static_cast<int>(na) || !sys.factor.factored()) {
      return bad(f + "Cholesky factor of order " + std::to_string(sys.factor.n()) +
                 (sys.factor.factored() ? "" : " (not factored)") + ", expected " +
                 std::to_string(na));
    }
    report.factor_active_patches.push_back(static_cast<int>(na));
  }
  RadiositySystem out;
  out.num_patches_ = num_patches;
  out.scalar_ = std::is_same_v<T, float> ? Scalar::kFloat : Scalar::kDouble;
  out.report_ = std::move(report);
  out.systems_ = std::move(systems);
  return out;
}

template StatusOr<RadiositySystem> RadiositySystem::FromParts<float>(
    int, AssemblyReport, std::vector<ChannelSystem<float>>);
template StatusOr<RadiositySystem> RadiositySystem::FromParts<double>(
    int, AssemblyReport, std::vector<ChannelSystem<double>>);

std::size_t RadiositySystem::factor_bytes(int k) const {
  return std::visit(
      [k](const auto& systems) {
        return systems.at(static_cast<std::size_t>(k)).factor.size_bytes();
      },
      systems_);
}

const std::vector<ChannelSystem<float>>* RadiositySystem::float_systems() const {
  return std::get_if<std::vector<ChannelSystem<float>>>(&systems_);
}
const std::vector<ChannelSystem<double>>* RadiositySystem::double_systems() const {
  return std::get_if<std::vector<ChannelSystem<double>>>(&systems_);
}

Status RadiositySystem::Solve(std::span<const float> e, std::span<float> b) const {
  return SolveBatchImpl<float>(1, e, b);
}
Status RadiositySystem::Solve(std::span<const double> e, std::span<double> b) const {
  return SolveBatchImpl<double>(1, e, b);
}
Status RadiositySystem::SolveBatch(int count, std::span<const float> e, std::span<float> b) const {
  return SolveBatchImpl<float>(count, e, b);
}
Status RadiositySystem::SolveBatch(int count, std::span<const double> e,
                                   std::span<double> b) const {
  return SolveBatchImpl<double>(count, e, b);
}

template <typename IO>
Status RadiositySystem::SolveBatchImpl(int count, std::span<const IO> emission,
                                       std::span<IO> radiosity) const {
  const std::size_t n = static_cast<std::size_t>(num_patches_);
  const std::size_t stride = n * kNumChannels;
  if (count < 0) return InvalidArgumentError("negative batch size " + std::to_string(count));
  if (emission.size() != stride * static_cast<std::size_t>(count)) {
    return InvalidArgumentError("emission has " + std::to_string(emission.size()) +
                                " values, expected " + std::to_string(stride * count) + " (" +
                                std::to_string(count) + " x " + std::to_string(n) +
                                " patches x 3 channels)");
  }
  if (radiosity.size() != emission.size()) {
    return InvalidArgumentError("radiosity output has " + std::to_string(radiosity.size()) +
                                " values, expected " + std::to_string(emission.size()));
  }
  for (std::size_t v = 0; v < emission.size(); ++v) {
    if (!(emission[v] >= 0) || !std::isfinite(emission[v])) {
      const std::size_t k = v / stride, i = (v % stride) / kNumChannels, c = v % kNumChannels;
      return InvalidArgumentError(
          (count > 1 ? "emission " + std::to_string(k) + ", " : std::string()) + "patch " +
          std::to_string(i) + ": emission " + kChannelNames[c] + " = " +
          Num(static_cast<double>(emission[v])) + " must be non-negative and finite");
    }
  }
  std::vector<std::span<const IO>> in(static_cast<std::size_t>(count));
  std::vector<std::span<IO>> out(static_cast<std::size_t>(count));
  for (std::size_t k = 0; k < in.size(); ++k) {
    in[k] = emission.subspan(k * stride, stride);
    out[k] = radiosity.subspan(k * stride, stride);
  }
  return SolveColumnsImpl<IO>(in, out);
}

Status RadiositySystem::SolveColumns(std::span<const std::span<const float>> emissions,
                                     std::span<const std::span<float>> radiosity) const {
  return SolveColumnsImpl<float>(emissions, radiosity);
}

template <typename IO>
Status RadiositySystem::SolveColumnsImpl(std::span<const std::span<const IO>> emission,
                                         std::span<const std::span<IO>> radiosity) const {
  const std::size_t stride = static_cast<std::size_t>(num_patches_) * kNumChannels;
  CHECK_EQ(emission.size(), radiosity.size());
  for (std::size_t k = 0; k < emission.size(); ++k) {
    CHECK_EQ(emission[k].size(), stride);
    CHECK_EQ(radiosity[k].size(), stride);
  }
  const int count = static_cast<int>(emission.size());
  if (count == 0) return OkStatus();

  auto solve = [&](const auto& systems) {
    using T = typename std::decay_t<decltype(systems)>::value_type::Scalar;
    // The channels each factor serves; its block has one column per
    // emission per channel.
    std::vector<std::vector<int>> factor_channels(systems.size());
    for (int c = 0; c < kNumChannels; ++c) {
      factor_channels[static_cast<std::size_t>(report_.channel_factor[static_cast<std::size_t>(c)])]
          .push_back(c);
    }
    auto columns = [&](std::size_t k) {
      return static_cast<int>(factor_channels[k].size()) * count;
    };
    // Column c of factor k's block: emission c / nc, channel
    // channels[c % nc] (nc = channels.size()). Returns the column's emission
    // and radiosity, and the channel's offset in each patch's RGB triple.
    auto column = [&](std::size_t k, int c) {
      const std::vector<int>& channels = factor_channels[k];
      const int nc = static_cast<int>(channels.size());
      const auto e = static_cast<std::size_t>(c / nc);
      return std::tuple{emission[e].data(), radiosity[e].data(),
                        static_cast<std::size_t>(channels[static_cast<std::size_t>(c % nc)])};
    };
    auto at = [](std::int32_t patch, std::size_t channel) {
      return static_cast<std::size_t>(patch) * kNumChannels + channel;
    };
    // Columns [first, first + ncols) of factor k: `load` sets the
    // radiosity of its black patches and returns the right-hand sides (null
    // when the factor has no active patch), `store` writes the solution
    // back. `own_kernels`: the black patches' light through the
    // few-right-hand-side kernel on this thread rather than OpenBLAS, whose
    // threads spin on the other cores for a while after each call and would
    // take them from the solve that follows (RfpCholesky::SolveTogether).
    auto load = [&](std::size_t k, int first, int ncols, bool own_kernels) -> T* {
      const ChannelSystem<T>& sys = systems[k];
      const int na = static_cast<int>(sys.active.size());
      const int np = static_cast<int>(sys.passive.size());
      for (int col = 0; col < ncols; ++col) {  // rho = 0: B = E exactly
        const auto [e, b, ch] = column(k, first + col);
        for (int p = 0; p < np; ++p) {
          const std::size_t i = at(sys.passive[static_cast<std::size_t>(p)], ch);
          b[i] = e[i];
        }
      }
      if (na == 0) return nullptr;
      T* w = Scratch<T>(1 + static_cast<int>(k), static_cast<std::size_t>(na) * ncols);
      for (int col = 0; col < ncols; ++col) {
        const auto [e, b, ch] = column(k, first + col);
        T* wc = w + static_cast<std::size_t>(col) * na;
        for (int a = 0; a < na; ++a) {
          const auto ia = static_cast<std::size_t>(a);
          wc[a] = sys.sqrt_d[ia] * static_cast<T>(e[at(sys.active[ia], ch)]);
        }
      }
      if (np > 0) {  // W += C E_0: the emission of black patches lights the rest
        T* e0 = Scratch<T>(0, static_cast<std::size_t>(np) * ncols);
        for (int col = 0; col < ncols; ++col) {
          const auto [e, b, ch] = column(k, first + col);
          for (int p = 0; p < np; ++p) {
            e0[static_cast<std::size_t>(col) * np + p] =
                static_cast<T>(e[at(sys.passive[static_cast<std::size_t>(p)], ch)]);
          }
        }
        if constexpr (std::is_same_v<T, float>) {
          if (own_kernels) {  // W -= C (-E_0)
            for (std::size_t v = 0; v < static_cast<std::size_t>(np) * ncols; ++v) e0[v] = -e0[v];
            MultiRhsUpdate('N', na, np, sys.passive_coupling.data(), na, e0, w, ncols, na);
            return w;
          }
        }
        blas::Ops<T>::gemm('N', 'N', na, ncols, np, T(1), sys.passive_coupling.data(), na, e0, np,
                           T(1), w, na);
      }
      return w;
    };
    auto store = [&](std::size_t k, int first, int ncols, const T* w) {
      const ChannelSystem<T>& sys = systems[k];
      const int na = static_cast<int>(sys.active.size());
      for (int col = 0; col < ncols; ++col) {
        const auto [e, b, ch] = column(k, first + col);
        const T* wc = w + static_cast<std::size_t>(col) * na;
        for (int a = 0; a < na; ++a) {
          const auto ia = static_cast<std::size_t>(a);
          b[at(sys.active[ia], ch)] = static_cast<IO>(wc[a] / sys.sqrt_d[ia]);
        }
      }
    };
    // `threads` as in RfpCholesky::SolveMany.
    auto solve_factor = [&](std::size_t k, int first, int ncols, int threads) {
      T* w = load(k, first, ncols, false);
      if (w == nullptr) return;
      systems[k].factor.SolveMany(w, ncols, static_cast<int>(systems[k].active.size()), threads);
      store(k, first, ncols, w);
    };
    // A few columns per factor: each factor's solve is one core's work
    // (RfpCholesky's multi-RHS kernels), so the factors run side by side on
    // the cores, one whole factor per task; the factors left over when
    // they do not divide evenly among the cores are split by columns, so no
    // core idles through the last one (3 factors on 2 cores: f0 | f1, then
    // half of f2 each). One column per factor (a single dense request), or
    // one factor for every channel: too little work for a core per factor,
    // so every core works on all the factors at once, each update cut into
    // chunks (RfpCholesky::SolveTogether). Otherwise (double, small
    // factors, large batches) one factor at a time, each on every core.
    const int cores = HardwareThreads();
    const int num_factors = static_cast<int>(systems.size());
    bool side_by_side = num_factors > 1 && cores > 1;
    bool together = cores > 1;
    for (int k = 0; k < num_factors; ++k) {
      const RfpCholesky<T>& f = systems[static_cast<std::size_t>(k)].factor;
      const int cols = columns(static_cast<std::size_t>(k));
      side_by_side = side_by_side && f.UsesMultiRhsKernels(cols);
      together = together && f.UsesMultiRhsKernels(cols, 1);
    }
    if (side_by_side) {
      struct Task {
        std::size_t factor;
        int first, ncols;
      };
      std::vector<Task> tasks;
      const int leftover = num_factors % cores, whole = num_factors - leftover;
      for (int k = 0; k < num_factors; ++k) {
        const int cols = columns(static_cast<std::size_t>(k));
        // The leftover factors share the cores: cores / leftover pieces each.
        const int pieces = k < whole ? 1 : std::min(cols, std::max(1, cores / leftover));
        for (int p = 0; p < pieces; ++p) {
          const int c0 = cols * p / pieces, c1 = cols * (p + 1) / pieces;
          tasks.push_back({static_cast<std::size_t>(k), c0, c1 - c0});
        }
      }
      std::atomic<bool> out_of_memory{false};  // no exception may leave a helper thread
      RunOnAllCores(static_cast<int>(tasks.size()), [&](int t) {
        try {
          const Task& task = tasks[static_cast<std::size_t>(t)];
          solve_factor(task.factor, task.first, task.ncols, 1);
        } catch (const std::bad_alloc&) {
          out_of_memory = true;
        }
      });
      if (out_of_memory) throw std::bad_alloc();
    } else if (together) {
      std::vector<typename RfpCholesky<T>::Columns> parts;
      std::vector<std::size_t> factors;
      for (std::size_t k = 0; k < systems.size(); ++k) {
        T* w = load(k, 0, columns(k), true);
        if (w == nullptr) continue;
        parts.push_back(
            {&systems[k].factor, w, columns(k), static_cast<int>(systems[k].active.size())});
        factors.push_back(k);
      }
      RfpCholesky<T>::SolveTogether(parts.data(), static_cast<int>(parts.size()));
      for (std::size_t p = 0; p < parts.size(); ++p)
        store(factors[p], 0, parts[p].nrhs, parts[p].b);
    } else {
      for (std::size_t k = 0; k < systems.size(); ++k) solve_factor(k, 0, columns(k), 0);
    }
  };
  try {
    std::visit(solve, systems_);
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("out of memory for a batch of " + std::to_string(count));
  }
  return OkStatus();
}

template Status RadiositySystem::SolveBatchImpl<float>(int, std::span<const float>,
                                                       std::span<float>) const;
template Status RadiositySystem::SolveBatchImpl<double>(int, std::span<const double>,
                                                        std::span<double>) const;

namespace {

template <typename T>
void IncidentImpl(const std::vector<ChannelSystem<T>>& systems, const AssemblyReport& report,
                  std::span<const double> area, std::span<const Rgb> rho, std::span<const float> e,
                  std::span<const float> b, std::span<float> h) {
  const std::size_t n = area.size();
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t c = 0; c < kNumChannels; ++c) {
      const std::size_t k = i * kNumChannels + c;
      h[k] = rho[i][c] > 0 ? (b[k] - e[k]) / rho[i][c] : 0.0f;
    }
  }
  for (std::size_t c = 0; c < kNumChannels; ++c) {
    const ChannelSystem<T>& sys = systems[static_cast<std::size_t>(report.channel_factor[c])];
    const std::size_t na = sys.active.size();
    if (na == 0) continue;
    // G(a, p) = C(a, p) sqrt_d(a): the gather is C^T (sqrt_d .* B_active).
    std::vector<T> w(na);
    for (std::size_t a = 0; a < na; ++a) {
      w[a] = sys.sqrt_d[a] * static_cast<T>(b[static_cast<std::size_t>(sys.active[a]) * 3 + c]);
    }
    ParallelFor(0, static_cast<int>(sys.passive.size()), 64, [&](int p0, int p1) {
      for (int p = p0; p < p1; ++p) {
        const T* col = sys.passive_coupling.data() + static_cast<std::size_t>(p) * na;
        double sum = 0;
        for (std::size_t a = 0; a < na; ++a) sum += static_cast<double>(col[a]) * w[a];
        const auto i = static_cast<std::size_t>(sys.passive[static_cast<std::size_t>(p)]);
        h[i * kNumChannels + c] = static_cast<float>(sum / area[i]);
      }
    });
  }
}

}  // namespace

void RadiositySystem::IncidentFromPatches(std::span<const double> area_m2,
                                          std::span<const Rgb> reflectance,
                                          std::span<const float> emission,
                                          std::span<const float> radiosity,
                                          std::span<float> incident) const {
  const std::size_t n = static_cast<std::size_t>(num_patches_);
  CHECK_EQ(area_m2.size(), n);
  CHECK_EQ(reflectance.size(), n);
  CHECK_EQ(emission.size(), n * kNumChannels);
  CHECK_EQ(radiosity.size(), n * kNumChannels);
  CHECK_EQ(incident.size(), n * kNumChannels);
  if (const auto* f = float_systems()) {
    IncidentImpl(*f, report_, area_m2, reflectance, emission, radiosity, incident);
  } else {
    IncidentImpl(*double_systems(), report_, area_m2, reflectance, emission, radiosity, incident);
  }
}

std::array<double, kNumChannels> AbsorbedOverEmitted(std::span<const double> area_m2,
                                                     std::span<const Rgb> reflectance,
                                                     std::span<const float> emission,
                                                     std::span<const float> incident) {
  const std::size_t n = area_m2.size();
  CHECK_EQ(reflectance.size(), n);
  CHECK_EQ(emission.size(), n * kNumChannels);
  CHECK_EQ(incident.size(), n * kNumChannels);
  std::array<double, kNumChannels> emitted{}, absorbed{};
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t c = 0; c < kNumChannels; ++c) {
      emitted[c] += area_m2[i] * emission[kNumChannels * i + c];
      absorbed[c] += area_m2[i] * (1.0 - reflectance[i][c]) * incident[kNumChannels * i + c];
    }
  }
  std::array<double, kNumChannels> ratio{};
  for (std::size_t c = 0; c < kNumChannels; ++c) {
    ratio[c] = emitted[c] > 0 ? absorbed[c] / emitted[c] : std::numeric_limits<double>::quiet_NaN();
  }
  return ratio;
}

}  // namespace relight::engine
