// The distributed factorization backend (docs/scale.md): one scene's form
// factors, assembly, Cholesky factors and emitter-group responses on the K
// ranks of an MPI communicator, with ScaLAPACK.
//
// Every rank meshes the scene (deterministically, as relightd does), owns
// the blocks of a 2-D block-cyclic layout of the n x n matrix (blocks of
// block_size, a near-square process grid) and computes their entries of G
// itself (engine::CouplingBlocks: the single-process estimator, bit for
// bit). Assembly goes through engine/system_assembly.h, as
// RadiositySystem::Build does, with the row sums reduced across ranks. Per
// distinct channel S is assembled over all n patches, passive patches
// (rho = 0) as identity rows and columns: S is then the single-process
// matrix of the active patches with decoupled unit rows interleaved, its
// Cholesky factor that factor with the same unit rows, and the black
// patches' light enters the right-hand sides as C E_0 (reduced across
// ranks). pspotrf factors it, pspotrs solves every group's unit emission;
// the responses are gathered on rank 0. Results: result_files.h.
//
// Failure is collective: a rank whose step fails (Embree, memory, a
// factorization that is not positive definite, I/O) reports it at the
// step's end, every rank returns the same Status naming that rank, and no
// result directory appears. A rank that dies makes mpirun end the job; the
// result directory never appears either (it is renamed into place last).
#pragma once

#include <mpi.h>

#include <string>

#include "server/common/status.h"
#include "server/engine/form_factors.h"
#include "server/engine/mesher.h"
#include "server/engine/radiosity_system.h"

namespace relight::mpi {

// A deliberate failure for tests: rank `rank` fails at `stage` ("form_factors",
// "factor" or "write"), either with an error status (`kill` false) or by
// SIGKILL (`kill` true). At "factor" it strikes just before the rank enters
// pspotrf of the last factor, so the other ranks are inside it, waiting.
struct InjectedFault {
  int rank = -1;
  std::string stage;
  bool kill = false;
};

struct BackendOptions {
  std::string scene_path;  // a relight scene text file (server/engine/scene_file.h)
  engine::MeshOptions mesh;
  engine::FormFactorOptions form_factors;  // num_threads: per rank
  engine::Scalar scalar = engine::Scalar::kFloat;
  int block_size = 128;
  std::string out_dir;  // must not exist; created complete or not at all
  InjectedFault fault;
  bool verbose = true;  // rank 0 prints each stage on stdout
};

// Runs the whole job. Collective over `comm` (MPI_COMM_WORLD: BLACS's
// system context). Returns the same Status on every rank.
Status RunBackend(const BackendOptions& options, MPI_Comm comm);

}  // namespace relight::mpi
