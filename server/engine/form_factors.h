// Form factors: the symmetric coupling G = A F of a meshed scene, with
// visibility traced by Embree.
//
// Method (docs/scene.md has the derivation and measured accuracy):
//   G_ij = integral over the source patch s of F(dx -> o) dA_x * V_ij
// where the inner point-to-polygon factor F(dx -> o) is the closed-form
// Lambert contour sum over the other patch's edges (the polygon clipped to
// the hemisphere above x when it straddles s's plane), integrated with
// Gauss-Legendre points on s (1, 2 x 2 or near_points x near_points by the
// distance of the pair relative to its size; near pairs on adaptively split
// pieces of s), and V_ij is the fraction of unoccluded rays between
// stratified sample points of the two patches (pairs found partly blocked:
// near ones a fraction per piece of s, from rays out of its centre; others
// the kernel-weighted fraction of a second set of rays between points drawn
// for the pair). Of
// each pair the patch with the smaller area (ties: by centroid) is the
// source, so the estimate depends on the two patches only, not on which is
// the row or on their order in the mesh: G is stored once per unordered pair
// and is symmetric bit for bit. (The first visibility rays do depend on
// patch indices: their jitter is seeded by them; the second pass of a
// partly blocked pair is seeded by the two patches' centroids.)
// Pairs that cannot exchange light (one behind the other's plane, coplanar
// patches) are skipped and stay 0. Rays are traced only when some scene face
// could lie between the two patches (a conservative test on the faces'
// planes and bounding boxes); otherwise V = 1 without any ray.
//
// Thread safety: ComputeCoupling is reentrant (no shared state); it runs the
// rows of G on HardwareThreads() threads (or options.num_threads) and
// blocks until done. Ownership: the returned coupling owns its storage.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "server/common/status.h"
#include "server/engine/factor_hooks.h"
#include "server/engine/mesher.h"
#include "server/engine/scene.h"
#include "server/engine/symmetric_coupling.h"

namespace relight::engine {

enum class RayApi {
  kSingle,  // rtcOccluded1 per ray
  kStream,  // rtcOccluded1M over a row's rays at once
};

struct FormFactorOptions {
  // Visibility: rays = visibility_grid^2 per pair that needs rays, between
  // jittered stratified points (a visibility_grid x visibility_grid grid on
  // each patch). 1..16.
  int visibility_grid = 4;
  // Pairs whose first rays are partly blocked get as many rays again (the
  // ray count adapts to the pair where the estimate is uncertain), between
  // points drawn afresh for the pair, and their kernel-weighted unblocked
  // fraction replaces the first estimate (docs/scene.md, "Visibility").
  bool refine_partial = true;
  // Source quadrature per side for near pairs (centroid distance below
  // near_ratio x the larger patch diameter). 1..8.
  int near_points = 4;
  double near_ratio = 2.0;
  // Beyond far_ratio x the larger diameter one point (the centroid) is used;
  // in between 2 x 2.
  double far_ratio = 6.0;
  RayApi ray_api = RayApi::kStream;
  int num_threads = 0;  // 0: all hardware threads

  std::string ToString() const;
};

struct FormFactorStats {
  int64_t pairs = 0;          // unordered pairs i > j
  int64_t pairs_facing = 0;   // pairs whose unoccluded factor was computed
  int64_t pairs_traced = 0;   // pairs that needed rays
  int64_t pairs_refined = 0;  // of those, partly occluded pairs given a second pass of rays
  int64_t rays = 0;           // occlusion rays traced
  double seconds = 0;         // wall time of ComputeCoupling
  std::string ToString() const;
};

// Validates `options`, builds the Embree scene of `scene`, and computes G
// for every patch pair of `mesh`. hooks.progress sees the fraction of pairs
// done (called on the calling thread); hooks.cancel is polled between blocks
// of rows.
// REQUIRES: ValidateScene(scene) is OK and mesh = MeshScene(scene, ...).
// On success returns G (entries >= 0, diagonal 0) and fills *stats when not
// null. Errors: INVALID_ARGUMENT for options out of range; CANCELLED;
// RESOURCE_EXHAUSTED when G cannot be allocated or Embree runs out of
// memory; INTERNAL for other Embree errors. Nothing is returned on failure.
StatusOr<SymmetricCoupling> ComputeCoupling(const Scene& scene, const Mesh& mesh,
                                            const FormFactorOptions& options = {},
                                            const JobHooks& hooks = {},
                                            FormFactorStats* stats = nullptr);

// G's entries for pieces of the matrix, for a caller that owns only some of
// them (a rank of the distributed backend, server/mpi/, owns the blocks of
// a 2-D block-cyclic layout). Every entry is the estimate ComputeCoupling
// gives for that pair, bit for bit: both run the same per-pair code, and an
// entry depends on its two patches only, never on which other pairs are
// computed alongside (tests/engine/form_factors_test.cc,
// BlocksEqualComputeCoupling).
//
// Thread safety: ComputeLower may be called from one thread at a time (it
// runs options.num_threads threads itself). Holds references to the scene
// and the mesh given to Create, which must outlive it. Move-only.
class CouplingBlocks {
 public:
  // Validates `options` and builds the Embree scene and the per-patch data
  // (sample points, culling bits: O(n x faces), once for all blocks).
  // REQUIRES: as ComputeCoupling. Errors: as ComputeCoupling.
  static StatusOr<CouplingBlocks> Create(const Scene& scene, const Mesh& mesh,
                                         const FormFactorOptions& options = {});
  CouplingBlocks(CouplingBlocks&&) noexcept;
  CouplingBlocks& operator=(CouplingBlocks&&) noexcept;
  CouplingBlocks(const CouplingBlocks&) = delete;
  CouplingBlocks& operator=(const CouplingBlocks&) = delete;
  ~CouplingBlocks();

  int num_patches() const;

  // The lower-triangle entries (j <= i) of rows [row_begin, row_end) x
  // columns [col_begin, col_end): G(i, j) goes to
  // out[(i - row_begin) + (j - col_begin) * ld] (column-major, as a
  // ScaLAPACK local array); the diagonal gets 0; entries with j > i are not
  // written. REQUIRES 0 <= begin <= end <= num_patches() for both ranges and
  // ld >= row_end - row_begin. Errors: RESOURCE_EXHAUSTED or INTERNAL from
  // Embree (the block's contents are then unspecified).
  Status ComputeLower(int row_begin, int row_end, int col_begin, int col_end, float* out,
                      int64_t ld);

  // Counts over every ComputeLower call so far (pairs: the entries with
  // j < i computed; seconds: their wall time).
  FormFactorStats stats() const;

 private:
  struct Impl;
  explicit CouplingBlocks(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The unoccluded point-to-polygon form factor from a differential area at x
// with unit normal n_x to the polygon p[0..m) (counter-clockwise seen from its
// front), by the Lambert contour sum. The polygon must lie in the closed
// half-space n_x . (y - x) >= 0 and face x; exposed for tests.
double PointToPolygonFactor(Vec3 x, Vec3 n_x, const Vec3* p, int m);

// The same for a polygon (m <= 4) that may reach below x's tangent plane:
// the part in n_x . (y - x) >= 0 (Sutherland-Hodgman), 0 when nothing of it
// is above. The polygon must face x.
double ClippedPointToPolygonFactor(Vec3 x, Vec3 n_x, const Vec3* p, int m);

}  // namespace relight::engine
