// relight-mpi: the distributed factorization backend (docs/scale.md).
//
//   mpirun -np K relight-mpi --scene FILE --out DIR [options]
//
// Flags parse the same on every rank; the work is server/mpi/backend.h's.
// Exit status: 0 when DIR is complete; 1 when the job failed (rank 0 prints
// the reason, DIR does not exist); 2 for bad flags.
#include <mpi.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "server/engine/rfp_cholesky.h"
#include "server/mpi/backend.h"

namespace {

constexpr const char* kUsage =
    "usage: mpirun -np K relight-mpi --scene FILE --out DIR [options]\n"
    "  --scene FILE          relight scene text (docs/scene.md)\n"
    "  --out DIR             result directory (must not exist; docs/scale.md)\n"
    "  --max-edge M          longest patch edge, metres (default 0.25)\n"
    "  --target-patches N    mesh to at most N patches instead\n"
    "  --double              factor in double precision (default float)\n"
    "  --block NB            ScaLAPACK block size (default 128)\n"
    "  --threads T           form-factor threads per rank (default 1)\n"
    "  --blas-threads T      OpenBLAS threads per rank (default 1)\n"
    "  --visibility-grid K   form-factor visibility rays K x K per pair (default 4)\n"
    "  --inject-fault R:STAGE:HOW  tests: rank R fails at STAGE (form_factors,\n"
    "                        factor, write), HOW = status or kill\n"
    "  --quiet               no progress lines\n";

bool ParseInt(const char* s, int* out) {
  char* end = nullptr;
  const long v = std::strtol(s, &end, 10);
  if (end == s || *end != '\0' || v < 0 || v > 1'000'000'000) return false;
  *out = static_cast<int>(v);
  return true;
}

// Returns an empty string on success, else what is wrong.
std::string ParseFlags(int argc, char** argv, relight::mpi::BackendOptions* o, int* blas_threads) {
  o->mesh.max_edge_m = 0.25;
  o->form_factors.num_threads = 1;
  for (int a = 1; a < argc; ++a) {
    const std::string flag = argv[a];
    auto value = [&]() -> const char* { return a + 1 < argc ? argv[++a] : nullptr; };
    const char* v = nullptr;
    if (flag == "--double") {
      o->scalar = relight::engine::Scalar::kDouble;
    } else if (flag == "--quiet") {
      o->verbose = false;
    } else if ((v = value()) == nullptr) {
      return "missing value or unknown flag " + flag;
    } else if (flag == "--scene") {
      o->scene_path = v;
    } else if (flag == "--out") {
      o->out_dir = v;
    } else if (flag == "--max-edge") {
      char* end = nullptr;
      o->mesh.max_edge_m = std::strtod(v, &end);
      if (end == v || *end != '\0' || !(o->mesh.max_edge_m > 0))
        return std::string("bad --max-edge ") + v;
      o->mesh.target_patches = 0;
    } else if (flag == "--target-patches") {
      int t = 0;
      if (!ParseInt(v, &t) || t < 1) return std::string("bad --target-patches ") + v;
      o->mesh.target_patches = t;
      o->mesh.max_edge_m = 0;
    } else if (flag == "--block") {
      if (!ParseInt(v, &o->block_size) || o->block_size < 1) return std::string("bad --block ") + v;
    } else if (flag == "--threads") {
      if (!ParseInt(v, &o->form_factors.num_threads) || o->form_factors.num_threads < 1)
        return std::string("bad --threads ") + v;
    } else if (flag == "--blas-threads") {
      if (!ParseInt(v, blas_threads) || *blas_threads < 1)
        return std::string("bad --blas-threads ") + v;
    } else if (flag == "--visibility-grid") {
      if (!ParseInt(v, &o->form_factors.visibility_grid))
        return std::string("bad --visibility-grid ") + v;
    } else if (flag == "--inject-fault") {
      const std::string spec = v;
      const std::size_t c1 = spec.find(':'), c2 = spec.rfind(':');
      if (c1 == std::string::npos || c2 == c1) return "bad --inject-fault " + spec;
      const std::string how = spec.substr(c2 + 1);
      o->fault.stage = spec.substr(c1 + 1, c2 - c1 - 1);
      if (!ParseInt(spec.substr(0, c1).c_str(), &o->fault.rank) ||
          (how != "status" && how != "kill") ||
          (o->fault.stage != "form_factors" && o->fault.stage != "factor" &&
           o->fault.stage != "write")) {
        return "bad --inject-fault " + spec;
      }
      o->fault.kill = how == "kill";
    } else {
      return "unknown flag " + flag;
    }
  }
  if (o->scene_path.empty() || o->out_dir.empty()) return "--scene and --out are required";
  return "";
}

}  // namespace

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  int rank = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  relight::mpi::BackendOptions options;
  int blas_threads = 1;
  const std::string bad = ParseFlags(argc, argv, &options, &blas_threads);
  if (!bad.empty()) {
    if (rank == 0) std::fprintf(stderr, "relight-mpi: %s\n%s", bad.c_str(), kUsage);
    MPI_Finalize();
    return 2;
  }
  relight::engine::SetBlasNumThreads(blas_threads);
  const relight::Status status = relight::mpi::RunBackend(options, MPI_COMM_WORLD);
  if (!status.ok() && rank == 0) {
    std::fprintf(stderr, "relight-mpi: FAILED: %s\n", status.ToString().c_str());
  }
  MPI_Finalize();
  return status.ok() ? 0 : 1;
}
