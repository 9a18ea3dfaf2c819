// The files relight-mpi leaves for relightd (docs/scale.md, "Result
// files"): a directory holding
//   manifest.txt           what the job computed, and the size and XXH64 of
//                          every other file (the commit record: written last)
//   responses.bin          per emitter group, n x 3 float32 radiosity
//                          (patch-major, groups in manifest order)
//   factor<k>.rank<r>.bin  rank r's local array of factor k's Cholesky factor
//                          L (lower, S = L L^T over all n patches, passive
//                          patches as identity rows), ScaLAPACK's 2-D
//                          block-cyclic layout, column-major, float32 or
//                          float64 as the manifest says
// Everything is little-endian. The directory is created under a temporary
// name and renamed when complete, so a reader that finds it finds all of it.
//
// This library has no MPI dependency: relightd and the tests read results
// with it. Thread safety: free functions without shared state.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "server/common/status.h"
#include "server/engine/radiosity_system.h"

namespace relight::mpi {

// First line of manifest.txt; a reader refuses any other.
inline constexpr const char* kManifestMagic = "relight-mpi-result 1";
inline constexpr const char* kManifestName = "manifest.txt";
inline constexpr const char* kResponsesName = "responses.bin";

// Global index of local index `local` in a block-cyclic distribution of
// blocks of `block` over `procs` processes, on process `proc` (first block
// on process 0): ScaLAPACK's INDXL2G.
inline int64_t BlockCyclicGlobal(int64_t local, int block, int proc, int procs) {
  return (local / block * procs + proc) * block + local % block;
}

// One rank's file of one factor.
struct FactorFile {
  int factor = 0;
  int rank = 0, prow = 0, pcol = 0;
  int64_t local_rows = 0, local_cols = 0;  // its column-major array's shape
  uint64_t bytes = 0;
  uint64_t xxh64 = 0;
  std::string name;
};

struct MpiResult {
  int num_patches = 0;
  engine::Scalar scalar = engine::Scalar::kFloat;
  int block_size = 0;
  int nprow = 0, npcol = 0;
  int num_factors = 0;
  std::array<int, engine::kNumChannels> channel_factor{};
  std::vector<int> factor_active;  // per factor: patches with rho > 0
  std::vector<FactorFile> factor_files;
  std::vector<std::string> group_names;  // sorted, as the service orders them
  uint64_t responses_bytes = 0;
  uint64_t responses_xxh64 = 0;
  // Wall times of the job's stages (rank 0's clock, after a barrier) and
  // the factorizations' rate, n^3/3 flops per factor over factor_s.
  double form_factors_s = 0, assembly_s = 0, factor_s = 0, solve_s = 0, write_s = 0;
  double factor_gflops = 0;

  std::string ToString() const;
};

// XXH64 (seed 0) of `size` bytes.
uint64_t Checksum(const void* data, std::size_t size);

// manifest.txt's text for `result`.
std::string ManifestText(const MpiResult& result);

// Reads and checks dir/manifest.txt (sizes and shapes consistent, the
// magic line). NOT_FOUND if there is no manifest; DATA_LOSS naming the line
// otherwise. Does not read the other files.
StatusOr<MpiResult> ReadManifest(const std::string& dir);

// The group responses (result.group_names order), each n x 3, verified
// against the manifest's size and checksum (DATA_LOSS if they differ).
StatusOr<std::vector<std::vector<float>>> ReadResponses(const std::string& dir,
                                                        const MpiResult& result);

// Factor k as a dense n x n column-major array holding L's lower triangle
// (the strict upper triangle 0), assembled from every rank's file, each
// verified against the manifest. For tests and small n: n^2 values.
// DATA_LOSS on a size or checksum mismatch; INVALID_ARGUMENT if the scalar
// type is not the manifest's.
template <typename T>
StatusOr<std::vector<T>> ReadFactorDense(const std::string& dir, const MpiResult& result, int k);

}  // namespace relight::mpi
