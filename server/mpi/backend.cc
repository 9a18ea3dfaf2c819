#include "server/mpi/backend.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <new>
#include <vector>

#include "server/engine/scene_file.h"
#include "server/engine/system_assembly.h"
#include "server/mpi/result_files.h"
#include "server/mpi/scalapack.h"

namespace relight::mpi {
namespace {

namespace fs = std::filesystem;

// Every rank passes its own outcome of a step; all return OK if every rank
// succeeded, else the failure of the lowest failing rank, prefixed with it.
Status Agree(MPI_Comm comm, const Status& mine) {
  int rank = 0, size = 0;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  int failing = mine.ok() ? size : rank, first = size;
  MPI_Allreduce(&failing, &first, 1, MPI_INT, MPI_MIN, comm);
  if (first == size) return OkStatus();
  int code = static_cast<int>(mine.code());
  std::string message = mine.message();
  int length = static_cast<int>(message.size());
  MPI_Bcast(&code, 1, MPI_INT, first, comm);
  MPI_Bcast(&length, 1, MPI_INT, first, comm);
  message.resize(static_cast<std::size_t>(length));
  MPI_Bcast(message.data(), length, MPI_CHAR, first, comm);
  return Status(static_cast<StatusCode>(code), "rank " + std::to_string(first) + ": " + message);
}

// Runs a rank's local part of a step; memory exhaustion becomes a Status.
Status Local(const std::function<Status()>& step) {
  try {
    return step();
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("out of memory");
  }
}

// The near-square process grid: nprow the largest divisor of K <= sqrt(K).
void GridShape(int ranks, int* nprow, int* npcol) {
  int r = static_cast<int>(std::sqrt(static_cast<double>(ranks)));
  while (r > 1 && ranks % r != 0) --r;
  *nprow = std::max(1, r);
  *npcol = ranks / *nprow;
}

// A BLACS process grid over `comm`, released on destruction.
class BlacsGrid {
 public:
  BlacsGrid(MPI_Comm comm, int nprow, int npcol) {
    handle_ = Csys2blacs_handle(comm);
    context_ = handle_;
    Cblacs_gridinit(&context_, "Row", nprow, npcol);
    Cblacs_gridinfo(context_, &nprow_, &npcol_, &myrow_, &mycol_);
  }
  BlacsGrid(const BlacsGrid&) = delete;
  BlacsGrid& operator=(const BlacsGrid&) = delete;
  ~BlacsGrid() {
    if (myrow_ >= 0) Cblacs_gridexit(context_);
    Cfree_blacs_system_handle(handle_);
  }
  int context() const { return context_; }
  int nprow() const { return nprow_; }
  int npcol() const { return npcol_; }
  int myrow() const { return myrow_; }
  int mycol() const { return mycol_; }

 private:
  int handle_ = 0, context_ = 0;
  int nprow_ = 0, npcol_ = 0, myrow_ = -1, mycol_ = -1;
};

// This rank's share of a block-cyclic m x n matrix: its local array's shape
// and its descriptor.
struct Local2d {
  int rows = 0, cols = 0, ld = 1;
  int desc[9] = {};
};

StatusOr<Local2d> Distribute(const BlacsGrid& grid, int m, int n, int nb) {
  Local2d l;
  const int zero = 0, myrow = grid.myrow(), mycol = grid.mycol(), nprow = grid.nprow(),
            npcol = grid.npcol();
  l.rows = numroc_(&m, &nb, &myrow, &zero, &nprow);
  l.cols = numroc_(&n, &nb, &mycol, &zero, &npcol);
  l.ld = std::max(1, l.rows);
  int info = 0, context = grid.context();
  descinit_(l.desc, &m, &n, &nb, &nb, &zero, &zero, &context, &l.ld, &info);
  if (info != 0) return InternalError("descinit: argument " + std::to_string(-info) + " illegal");
  return l;
}

double Now() { return MPI_Wtime(); }

// Writes `size` bytes to `path` and fsyncs it.
Status WriteFile(const std::string& path, const void* data, std::size_t size) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return InternalError("cannot create " + path + ": " + std::strerror(errno));
  const char* p = static_cast<const char*>(data);
  std::size_t left = size;
  while (left > 0) {
    const ssize_t w = ::write(fd, p, left);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      return InternalError("cannot write " + path + ": " + why);
    }
    p += w;
    left -= static_cast<std::size_t>(w);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    return InternalError("cannot write " + path + ": " + std::strerror(errno));
  }
  return OkStatus();
}

void MaybeFault(const InjectedFault& fault, int rank, const char* stage, Status* status) {
  if (fault.rank != rank || fault.stage != stage) return;
  if (fault.kill) {
    std::fprintf(stderr, "relight-mpi: rank %d: injected fault: SIGKILL at %s\n", rank, stage);
    std::fflush(stderr);
    ::raise(SIGKILL);
  }
  *status = InternalError(std::string("injected fault at ") + stage);
}

// The job's state shared by the steps of one rank.
struct Job {
  Job(const BackendOptions& options, MPI_Comm communicator) : o(options), comm(communicator) {}

  const BackendOptions& o;
  MPI_Comm comm;
  int rank = 0, ranks = 0;
  engine::Scene scene;
  engine::Mesh mesh;
  int n = 0;
  std::vector<double> area;
  std::vector<engine::Rgb> rho;
  // Emitter groups, as the service derives them (served_scene.cc,
  // DeriveEmitters and GroupEmissions): sorted unique names, and per group
  // the patches' own emission on its surfaces, zero elsewhere.
  std::vector<std::string> group_names;
  std::vector<std::vector<float>> group_emission;  // per group: n x 3
  MpiResult result;
  std::string tmp_dir;

  void Say(const std::string& what) const {
    if (rank == 0 && o.verbose) {
      std::printf("relight-mpi: %s\n", what.c_str());
      std::fflush(stdout);
    }
  }
};

Status LoadScene(Job& job) {
  std::string text;
  Status read = OkStatus();
  if (job.rank == 0) {
    read = Local([&]() -> Status {
      std::FILE* f = std::fopen(job.o.scene_path.c_str(), "rb");
      if (f == nullptr) return NotFoundError("cannot open scene " + job.o.scene_path);
      char buf[1 << 16];
      std::size_t got = 0;
      while ((got = std::fread(buf, 1, sizeof(buf), f)) > 0) text.append(buf, got);
      const bool failed = std::ferror(f) != 0;
      std::fclose(f);
      return failed ? InternalError("cannot read scene " + job.o.scene_path) : OkStatus();
    });
  }
  RELIGHT_RETURN_IF_ERROR(Agree(job.comm, read));
  // One reader, every rank the same bytes (a cluster's nodes need not see
  // the file).
  long long length = static_cast<long long>(text.size());
  MPI_Bcast(&length, 1, MPI_LONG_LONG, 0, job.comm);
  text.resize(static_cast<std::size_t>(length));
  MPI_Bcast(text.data(), static_cast<int>(length), MPI_CHAR, 0, job.comm);
  Status built = Local([&]() -> Status {
    RELIGHT_ASSIGN_OR_RETURN(job.scene, engine::ParseSceneText(text));
    RELIGHT_RETURN_IF_ERROR(engine::ValidateScene(job.scene));
    RELIGHT_ASSIGN_OR_RETURN(job.mesh, engine::MeshScene(job.scene, job.o.mesh));
    job.n = job.mesh.num_patches();
    job.area.resize(static_cast<std::size_t>(job.n));
    job.rho.resize(static_cast<std::size_t>(job.n));
    std::map<std::string, int> groups;
    for (const engine::Surface& s : job.scene.surfaces) {
      if (!s.emitter_group.empty()) groups.emplace(s.emitter_group, 0);
    }
    for (auto& [name, index] : groups) {
      index = static_cast<int>(job.group_names.size());
      job.group_names.push_back(name);
    }
    job.group_emission.assign(job.group_names.size(),
                              std::vector<float>(static_cast<std::size_t>(job.n) * 3, 0.0f));
    for (int p = 0; p < job.n; ++p) {
      const engine::Patch& patch = job.mesh.patches[static_cast<std::size_t>(p)];
      const engine::Surface& s = job.scene.surfaces[static_cast<std::size_t>(patch.surface)];
      job.area[static_cast<std::size_t>(p)] = patch.area_m2;
      job.rho[static_cast<std::size_t>(p)] = s.reflectance;
      if (s.emitter_group.empty()) continue;
      std::vector<float>& e =
          job.group_emission[static_cast<std::size_t>(groups.at(s.emitter_group))];
      for (int c = 0; c < 3; ++c)
        e[3 * static_cast<std::size_t>(p) + static_cast<std::size_t>(c)] =
            s.emission_w_m2[static_cast<std::size_t>(c)];
    }
    return engine::ValidatePatchInputs(job.area, job.rho);
  });
  return Agree(job.comm, built);
}

// Rank 0 creates the temporary result directory; every rank writes into it.
Status MakeTempDir(Job& job) {
  job.tmp_dir = job.o.out_dir + ".tmp";
  Status made = OkStatus();
  if (job.rank == 0) {
    made = Local([&]() -> Status {
      std::error_code ec;
      if (fs::exists(job.o.out_dir, ec)) {
        return AlreadyExistsError("output directory " + job.o.out_dir + " already exists");
      }
      fs::remove_all(job.tmp_dir, ec);  // a killed job's leftovers
      if (!fs::create_directories(job.tmp_dir, ec)) {
        return InternalError("cannot create " + job.tmp_dir + ": " + ec.message());
      }
      return OkStatus();
    });
  }
  return Agree(job.comm, made);
}

template <typename T>
Status FactorAndSolve(Job& job, const BlacsGrid& grid, const Local2d& mat,
                      const std::vector<float>& g_local, const std::vector<double>& scale,
                      const engine::ChannelGrouping& distinct,
                      std::vector<float>& responses /* groups x n x 3, own entries only */) {
  const int nb = job.o.block_size, n = job.n;
  const int groups = static_cast<int>(job.group_names.size());
  const int one = 1;
  auto global_row = [&](int li) {
    return static_cast<int>(BlockCyclicGlobal(li, nb, grid.myrow(), grid.nprow()));
  };
  auto global_col = [&](int lj) {
    return static_cast<int>(BlockCyclicGlobal(lj, nb, grid.mycol(), grid.npcol()));
  };
  std::vector<T> s_local;
  for (int k = 0; k < static_cast<int>(distinct.representative.size()); ++k) {
    const int c = distinct.representative[static_cast<std::size_t>(k)];
    std::vector<int> channels;
    for (int ch = 0; ch < engine::kNumChannels; ++ch) {
      if (distinct.channel_factor[static_cast<std::size_t>(ch)] == k) channels.push_back(ch);
    }
    const int nch = static_cast<int>(channels.size());
    const int ncols = groups * nch;  // right-hand side q = group * nch + channel index
    auto emission = [&](int q, int patch) {
      return job.group_emission[static_cast<std::size_t>(
          q / nch)][3 * static_cast<std::size_t>(patch) +
                    static_cast<std::size_t>(channels[static_cast<std::size_t>(q % nch)])];
    };
    double t0 = Now();
    engine::ChannelPartition part;
    std::vector<double> ce0;  // C E_0 per right-hand side, n each
    Status assembled = Local([&]() -> Status {
      part = engine::PartitionChannel(job.area, job.rho, c);
      s_local.assign(static_cast<std::size_t>(mat.ld) * static_cast<std::size_t>(mat.cols), T(0));
      if (!part.passive.empty()) ce0.assign(static_cast<std::size_t>(n) * ncols, 0.0);
      for (int lj = 0; lj < mat.cols; ++lj) {
        const int j = global_col(lj);
        const int32_t aj = part.active_of[static_cast<std::size_t>(j)];
        const double sj = scale[static_cast<std::size_t>(j)];
        const double wj = part.inv_sqrt_d[static_cast<std::size_t>(j)];
        for (int li = 0; li < mat.rows; ++li) {
          const int i = global_row(li);
          if (i < j) continue;  // pspotrf('L') reads the lower triangle only
          const std::size_t at =
              static_cast<std::size_t>(li) + static_cast<std::size_t>(lj) * mat.ld;
          const int32_t ai = part.active_of[static_cast<std::size_t>(i)];
          const double g =
              engine::RescaledCoupling(g_local[at], scale[static_cast<std::size_t>(i)], sj);
          const double wi = part.inv_sqrt_d[static_cast<std::size_t>(i)];
          if (ai >= 0 && aj >= 0) {
            s_local[at] = static_cast<T>(engine::SystemEntry(i == j, g, wi, wj));
          } else if (i == j) {
            s_local[at] = T(1);             // a passive patch: a decoupled unit row
          } else if (ai >= 0 || aj >= 0) {  // one active, one passive: C's entry
            const int a = ai >= 0 ? i : j, p = ai >= 0 ? j : i;
            const T cap = static_cast<T>(engine::PassiveCouplingEntry(g, ai >= 0 ? wi : wj));
            for (int q = 0; q < ncols; ++q) {
              ce0[static_cast<std::size_t>(q) * n + static_cast<std::size_t>(a)] +=
                  static_cast<double>(cap) * static_cast<double>(emission(q, p));
            }
          }
        }
      }
      return OkStatus();
    });
    RELIGHT_RETURN_IF_ERROR(Agree(job.comm, assembled));
    if (!ce0.empty()) {
      MPI_Allreduce(MPI_IN_PLACE, ce0.data(), static_cast<int>(ce0.size()), MPI_DOUBLE, MPI_SUM,
                    job.comm);
    }
    job.result.factor_active.push_back(static_cast<int>(part.active.size()));
    job.result.assembly_s += Now() - t0;

    const bool last = k == static_cast<int>(distinct.representative.size()) - 1;
    Status before = OkStatus();
    if (last && !job.o.fault.kill) MaybeFault(job.o.fault, job.rank, "factor", &before);
    RELIGHT_RETURN_IF_ERROR(Agree(job.comm, before));
    job.Say("factoring channel " + std::string(engine::ChannelName(c)) + " (" +
            std::to_string(part.active.size()) + " active patches of " + std::to_string(n) + ")");
    MPI_Barrier(job.comm);
    // A killed rank dies here, past the barrier: the others are in pspotrf.
    if (last && job.o.fault.kill) MaybeFault(job.o.fault, job.rank, "factor", &before);
    t0 = Now();
    int info = 0;
    Pblas<T>::potrf("L", &n, s_local.data(), &one, &one, mat.desc, &info);
    MPI_Barrier(job.comm);
    const double seconds = Now() - t0;
    job.result.factor_s += seconds;
    Status factored = OkStatus();
    const std::string where = "channel " + std::string(engine::ChannelName(c));
    if (info > 0) {
      factored = FailedPreconditionError(
          where + ": the system is not numerically positive definite at patch " +
          std::to_string(info - 1) + " (pspotrf info " + std::to_string(info) + ")");
    } else if (info < 0) {
      factored = InternalError(where + ": pspotrf argument " + std::to_string(-info) + " illegal");
    } else {
      // LAPACK's test lets NaN through: check the own diagonal entries.
      for (int lj = 0; lj < mat.cols && factored.ok(); ++lj) {
        const int j = global_col(lj);
        for (int li = 0; li < mat.rows; ++li) {
          if (global_row(li) != j) continue;
          const T d = s_local[static_cast<std::size_t>(li) + static_cast<std::size_t>(lj) * mat.ld];
          if (!(d > T(0)) || !std::isfinite(d)) {
            factored = FailedPreconditionError(where + ": factor diagonal at patch " +
                                               std::to_string(j) + " is not positive and finite");
          }
        }
      }
    }
    RELIGHT_RETURN_IF_ERROR(Agree(job.comm, factored));

    // The group responses: right-hand sides D^1/2 E + C E_0 over the active
    // patches (0 on the passive rows, whose unit rows give y = 0), as
    // RadiositySystem::SolveColumns forms them; then B = D^-1/2 y, and
    // B = E on the passive patches.
    t0 = Now();
    if (ncols > 0) {
      RELIGHT_ASSIGN_OR_RETURN(Local2d rhs, Distribute(grid, n, ncols, nb));
      std::vector<T> b;
      Status filled = Local([&]() -> Status {
        b.assign(static_cast<std::size_t>(rhs.ld) * static_cast<std::size_t>(rhs.cols), T(0));
        for (int lj = 0; lj < rhs.cols; ++lj) {
          const int q = global_col(lj);
          for (int li = 0; li < rhs.rows; ++li) {
            const int i = global_row(li);
            const int32_t ai = part.active_of[static_cast<std::size_t>(i)];
            if (ai < 0) continue;
            T w = static_cast<T>(part.sqrt_d[static_cast<std::size_t>(ai)]) *
                  static_cast<T>(emission(q, i));
            if (!ce0.empty())
              w += static_cast<T>(
                  ce0[static_cast<std::size_t>(q) * n + static_cast<std::size_t>(i)]);
            b[static_cast<std::size_t>(li) + static_cast<std::size_t>(lj) * rhs.ld] = w;
          }
        }
        return OkStatus();
      });
      RELIGHT_RETURN_IF_ERROR(Agree(job.comm, filled));
      info = 0;
      Pblas<T>::potrs("L", &n, &ncols, s_local.data(), &one, &one, mat.desc, b.data(), &one, &one,
                      rhs.desc, &info);
      RELIGHT_RETURN_IF_ERROR(Agree(
          job.comm, info == 0
                        ? OkStatus()
                        : InternalError("pspotrs argument " + std::to_string(-info) + " illegal")));
      for (int lj = 0; lj < rhs.cols; ++lj) {
        const int q = global_col(lj);
        const int group = q / nch, ch = channels[static_cast<std::size_t>(q % nch)];
        for (int li = 0; li < rhs.rows; ++li) {
          const int i = global_row(li);
          const int32_t ai = part.active_of[static_cast<std::size_t>(i)];
          const T y = b[static_cast<std::size_t>(li) + static_cast<std::size_t>(lj) * rhs.ld];
          const float value =
              ai >= 0 ? static_cast<float>(
                            y / static_cast<T>(part.sqrt_d[static_cast<std::size_t>(ai)]))
                      : emission(q, i);
          responses[(static_cast<std::size_t>(group) * n + static_cast<std::size_t>(i)) * 3 +
                    static_cast<std::size_t>(ch)] = value;
        }
      }
    }
    job.result.solve_s += Now() - t0;

    // This rank's local array of the factor, under its temporary name.
    t0 = Now();
    Status wrote = OkStatus();
    MaybeFault(job.o.fault, job.rank, "write", &wrote);
    FactorFile file;
    file.factor = k;
    file.rank = job.rank;
    file.prow = grid.myrow();
    file.pcol = grid.mycol();
    file.local_rows = mat.rows;
    file.local_cols = mat.cols;
    file.name = "factor" + std::to_string(k) + ".rank" + std::to_string(job.rank) + ".bin";
    if (wrote.ok()) {
      wrote = Local([&]() -> Status {
        // The local array without the padding rows of an empty share
        // (ld = max(1, rows)).
        const std::size_t bytes =
            static_cast<std::size_t>(mat.rows) * static_cast<std::size_t>(mat.cols) * sizeof(T);
        file.bytes = bytes;
        file.xxh64 = Checksum(s_local.data(), bytes);
        return WriteFile(job.tmp_dir + "/" + file.name, s_local.data(), bytes);
      });
    }
    RELIGHT_RETURN_IF_ERROR(Agree(job.comm, wrote));
    // Rank 0 learns every rank's file (fixed-size records).
    const long long mine[6] = {file.prow,
                               file.pcol,
                               file.local_rows,
                               file.local_cols,
                               static_cast<long long>(file.bytes),
                               static_cast<long long>(file.xxh64)};
    std::vector<long long> all(static_cast<std::size_t>(6 * job.ranks));
    MPI_Gather(mine, 6, MPI_LONG_LONG, all.data(), 6, MPI_LONG_LONG, 0, job.comm);
    if (job.rank == 0) {
      for (int r = 0; r < job.ranks; ++r) {
        const long long* rec = &all[static_cast<std::size_t>(6 * r)];
        FactorFile f;
        f.factor = k;
        f.rank = r;
        f.prow = static_cast<int>(rec[0]);
        f.pcol = static_cast<int>(rec[1]);
        f.local_rows = rec[2];
        f.local_cols = rec[3];
        f.bytes = static_cast<uint64_t>(rec[4]);
        f.xxh64 = static_cast<uint64_t>(rec[5]);
        f.name = "factor" + std::to_string(k) + ".rank" + std::to_string(r) + ".bin";
        job.result.factor_files.push_back(f);
      }
    }
    job.result.write_s += Now() - t0;
    const double flops = static_cast<double>(n) * n * n / 3.0;
    job.Say("channel " + std::string(engine::ChannelName(c)) + " factored in " +
            std::to_string(seconds) + " s (" + std::to_string(flops / seconds * 1e-9) +
            " GFLOP/s)");
  }
  return OkStatus();
}

Status Run(Job& job) {
  RELIGHT_RETURN_IF_ERROR(LoadScene(job));
  const int n = job.n, nb = job.o.block_size;
  int nprow = 1, npcol = 1;
  GridShape(job.ranks, &nprow, &npcol);
  BlacsGrid grid(job.comm, nprow, npcol);
  RELIGHT_ASSIGN_OR_RETURN(Local2d mat, Distribute(grid, n, n, nb));
  job.Say(std::to_string(n) + " patches, " + std::to_string(job.group_names.size()) +
          " emitter group(s), " + std::to_string(nprow) + " x " + std::to_string(npcol) +
          " process grid, blocks of " + std::to_string(nb));
  RELIGHT_RETURN_IF_ERROR(MakeTempDir(job));

  // Form factors: this rank's blocks of G's lower triangle.
  double t0 = Now();
  std::vector<float> g_local;
  Status computed = Local([&]() -> Status {
    RELIGHT_ASSIGN_OR_RETURN(
        engine::CouplingBlocks blocks,
        engine::CouplingBlocks::Create(job.scene, job.mesh, job.o.form_factors));
    g_local.assign(static_cast<std::size_t>(mat.ld) * static_cast<std::size_t>(mat.cols), 0.0f);
    for (int lbj = 0; lbj * nb < mat.cols; ++lbj) {
      const int c0 = static_cast<int>(BlockCyclicGlobal(lbj * nb, nb, grid.mycol(), npcol));
      const int c1 = std::min(n, c0 + nb);
      for (int lbi = 0; lbi * nb < mat.rows; ++lbi) {
        const int r0 = static_cast<int>(BlockCyclicGlobal(lbi * nb, nb, grid.myrow(), nprow));
        const int r1 = std::min(n, r0 + nb);
        if (r1 <= c0) continue;  // strictly above the diagonal: never read
        RELIGHT_RETURN_IF_ERROR(blocks.ComputeLower(
            r0, r1, c0, c1,
            g_local.data() + static_cast<std::size_t>(lbi) * nb +
                static_cast<std::size_t>(lbj) * nb * static_cast<std::size_t>(mat.ld),
            mat.ld));
      }
    }
    Status fault = OkStatus();
    MaybeFault(job.o.fault, job.rank, "form_factors", &fault);
    return fault;
  });
  RELIGHT_RETURN_IF_ERROR(Agree(job.comm, computed));
  MPI_Barrier(job.comm);
  job.result.form_factors_s = Now() - t0;
  job.Say("form factors in " + std::to_string(job.result.form_factors_s) + " s");

  // Row sums of G (each unordered pair once, into both rows), reduced
  // across ranks; then the shared rescale.
  t0 = Now();
  std::vector<double> row_sum(static_cast<std::size_t>(n), 0.0);
  Status checked = Local([&]() -> Status {
    for (int lj = 0; lj < mat.cols; ++lj) {
      const int j = static_cast<int>(BlockCyclicGlobal(lj, nb, grid.mycol(), npcol));
      for (int li = 0; li < mat.rows; ++li) {
        const int i = static_cast<int>(BlockCyclicGlobal(li, nb, grid.myrow(), nprow));
        if (i < j) continue;
        const float g =
            g_local[static_cast<std::size_t>(li) + static_cast<std::size_t>(lj) * mat.ld];
        if (!engine::CouplingEntryValid(g)) return engine::InvalidCouplingEntry(i, j, g);
        row_sum[static_cast<std::size_t>(i)] += g;
        if (i != j) row_sum[static_cast<std::size_t>(j)] += g;
      }
    }
    return OkStatus();
  });
  RELIGHT_RETURN_IF_ERROR(Agree(job.comm, checked));
  MPI_Allreduce(MPI_IN_PLACE, row_sum.data(), n, MPI_DOUBLE, MPI_SUM, job.comm);
  engine::AssemblyReport report;
  const std::vector<double> scale = engine::RescaleFromRowSums(job.area, row_sum, report);
  const engine::ChannelGrouping distinct = engine::GroupChannels(job.rho);
  const int num_factors = static_cast<int>(distinct.representative.size());
  job.result.assembly_s = Now() - t0;
  job.Say(std::to_string(num_factors) + " distinct channel(s), " +
          std::to_string(report.rows_rescaled) + " row(s) rescaled");

  const std::size_t stride = static_cast<std::size_t>(n) * 3;
  std::vector<float> responses(job.group_names.size() * stride, 0.0f);
  const Status factored =
      job.o.scalar == engine::Scalar::kFloat
          ? FactorAndSolve<float>(job, grid, mat, g_local, scale, distinct, responses)
          : FactorAndSolve<double>(job, grid, mat, g_local, scale, distinct, responses);
  RELIGHT_RETURN_IF_ERROR(factored);
  g_local = {};

  // Every response entry was set by the one rank that owns it (the others
  // hold 0), so the sum is exact.
  if (!responses.empty()) {
    MPI_Reduce(job.rank == 0 ? MPI_IN_PLACE : responses.data(), responses.data(),
               static_cast<int>(responses.size()), MPI_FLOAT, MPI_SUM, 0, job.comm);
  }

  // Rank 0 writes the responses and the manifest (the commit record) and
  // renames the directory into place.
  Status committed = OkStatus();
  if (job.rank == 0) {
    committed = Local([&]() -> Status {
      MpiResult& r = job.result;
      r.num_patches = n;
      r.scalar = job.o.scalar;
      r.block_size = nb;
      r.nprow = nprow;
      r.npcol = npcol;
      r.num_factors = num_factors;
      r.channel_factor = distinct.channel_factor;
      r.group_names = job.group_names;
      r.responses_bytes = responses.size() * sizeof(float);
      r.responses_xxh64 = Checksum(responses.data(), r.responses_bytes);
      double flops = 0;
      for (int k = 0; k < r.num_factors; ++k) flops += static_cast<double>(n) * n * n / 3.0;
      r.factor_gflops = r.factor_s > 0 ? flops / r.factor_s * 1e-9 : 0;
      RELIGHT_RETURN_IF_ERROR(
          WriteFile(job.tmp_dir + "/" + kResponsesName, responses.data(), r.responses_bytes));
      const std::string manifest = ManifestText(r);
      RELIGHT_RETURN_IF_ERROR(
          WriteFile(job.tmp_dir + "/" + kManifestName, manifest.data(), manifest.size()));
      std::error_code ec;
      fs::rename(job.tmp_dir, job.o.out_dir, ec);
      if (ec) {
        return InternalError("cannot rename " + job.tmp_dir + " to " + job.o.out_dir + ": " +
                             ec.message());
      }
      return OkStatus();
    });
  }
  RELIGHT_RETURN_IF_ERROR(Agree(job.comm, committed));
  job.Say("done: " + job.result.ToString());
  return OkStatus();
}

}  // namespace

Status RunBackend(const BackendOptions& options, MPI_Comm comm) {
  Job job(options, comm);
  MPI_Comm_rank(comm, &job.rank);
  MPI_Comm_size(comm, &job.ranks);
  if (options.block_size < 1) return InvalidArgumentError("block size must be positive");
  const Status status = Run(job);
  if (!status.ok() && job.rank == 0 && !job.tmp_dir.empty()) {
    std::error_code ec;  // nothing partial stays behind
    fs::remove_all(job.tmp_dir, ec);
  }
  return status;
}

}  // namespace relight::mpi
