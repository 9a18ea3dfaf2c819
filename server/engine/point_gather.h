// Point-to-patch configuration factors with visibility, and the gather of
// patch radiosity into illuminance at calculation points (DESIGN.md section
// 7, "Points in O(N)"):
//
//   E(x) = sum_j B_j F(x -> j)
//
// F(x -> j) is the configuration factor from a differential area at x (unit
// normal n) to patch j: the closed-form Lambert contour sum over j's edges
// (PointToPolygonFactor; j clipped to x's hemisphere where it straddles x's
// tangent plane), exact at any distance, 10 mm from a wall included, times
// the fraction of unoccluded Embree rays from x (lifted a little along n)
// to k x k stratified, jittered points on j (k = ceil(visibility_density x
// diameter / distance), clamped to [1, max_visibility_grid]: one ray for a
// small far patch). F = 0 when j lies on or behind x's tangent plane or x
// is on or behind j; pairs whose unoccluded factor is below min_factor are
// set to 0 without rays (so light never leaks through a wall; each such
// pair errs by less than min_factor).
//
// Memory: the factors are a dense row-major num_points x num_patches float
// matrix, 4 x m x n bytes (1000 points x 8000 patches: 32 MB). Callers must
// bound m x n (for example by the scene memory budget) before calling;
// RESOURCE_EXHAUSTED comes back only when the allocation itself fails.
//
// Thread safety: the functions are pure; ComputePointFactors runs its own
// parallel loop over the points and blocks until done; the EmbreeScene must
// be committed (safe to share).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "server/common/status.h"
#include "server/engine/calc_point.h"
#include "server/engine/embree_scene.h"
#include "server/engine/factor_hooks.h"
#include "server/engine/mesher.h"

namespace relight::engine {

struct PointFactorOptions {
  // Visibility rays per facing pair: k x k, k = ceil(visibility_density x
  // patch diameter / nearest distance), clamped to [1, max_visibility_grid]
  // (max_visibility_grid in [1, 16]; density >= 0).
  double visibility_density = 8;
  int max_visibility_grid = 4;
  // Pairs with a smaller unoccluded factor are 0 and trace no rays; >= 0.
  double min_factor = 1e-7;
  int num_threads = 0;  // 0: all hardware threads

  std::string ToString() const;
};

struct PointFactorStats {
  int64_t pairs = 0;         // points x patches
  int64_t pairs_facing = 0;  // pairs whose analytic factor was computed
  int64_t pairs_traced = 0;  // pairs that traced rays
  int64_t rays = 0;          // occlusion rays traced
  double seconds = 0;        // wall time of ComputePointFactors
  double pairs_per_second() const { return seconds > 0 ? double(pairs) / seconds : 0; }
  std::string ToString() const;
};

// Computes F(points[i] -> patch j) for every point and patch of `mesh`,
// with visibility against `scene` (the mesh's geometry, EmbreeScene::
// BuildFromMesh, plus any occluders). On success returns the row-major
// points.size() x mesh.num_patches() matrix (entry i * num_patches + j) and
// fills *stats when given. hooks.progress sees the fraction of points done
// (on the calling thread); hooks.cancel is polled between blocks of points.
// Errors: INVALID_ARGUMENT for options out of range, a moved-from scene, or
// a point with a non-finite position or a normal that is not unit (within
// 1e-6), naming its index; RESOURCE_EXHAUSTED when the matrix cannot be
// allocated; CANCELLED. Nothing is returned on failure.
StatusOr<std::vector<float>> ComputePointFactors(const EmbreeScene& scene, const Mesh& mesh,
                                                 std::span<const CalcPoint> points,
                                                 const PointFactorOptions& options = {},
                                                 const JobHooks& hooks = {},
                                                 PointFactorStats* stats = nullptr);

// The columns (patches) of a row-major num_points x num_patches factor
// matrix that some point sees (a non-zero factor), ascending. Points never
// see the patches behind them (a work plane, the floor below it), so keeping
// only these columns shrinks the matrix a gather reads, exactly.
std::vector<int32_t> SeenColumns(std::span<const float> factors, int num_points, int num_patches);

// Keeps `columns` (ascending, from SeenColumns) of the row-major num_points x
// num_patches matrix *factors, in place: it becomes num_points x
// columns.size(), row-major, and its memory is released to fit.
// REQUIRES: sizes agree and columns ascending and < num_patches (CHECKed).
void KeepColumns(std::vector<float>* factors, int num_points, int num_patches,
                 std::span<const int32_t> columns);

// The gather E = F V: `factors` the row-major num_points x num_columns
// matrix (of ComputePointFactors, or after KeepColumns), `values`
// num_columns rows of `width` floats each (row k: the quantity of column k's
// patch; width 3: its radiosity r g b, lm/m^2); writes num_points rows of
// `width` floats (lux, point-major) into `out`, by one single-precision GEMM.
// INVALID_ARGUMENT when the sizes disagree.
Status GatherInto(std::span<const float> factors, int num_points, int num_columns,
                  std::span<const float> values, int width, std::span<float> out);

// GatherInto for RGB radiosity of every patch (width 3), returning E.
StatusOr<std::vector<float>> GatherIlluminance(std::span<const float> factors, int num_points,
                                               int num_patches, std::span<const float> radiosity);

}  // namespace relight::engine
