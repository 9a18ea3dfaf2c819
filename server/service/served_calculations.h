// Calculation objects as the service serves them: points and grids where
// illuminance is computed (docs/lighting.md, "Calculation points and grids";
// DESIGN.md section 7, "Points in O(N)").
//
// For a point x with normal n:
//
//   E(x) = sum_l s_l D_l(x)  +  sum_j B_j F(x -> j)
//
// D_l the direct illuminance of luminaire l at unit level (DirectIlluminance-
// AtPoints), F the point-to-patch factors with visibility (ComputePointFactors),
// B the patch radiosity of the relight. Each object keeps, once computed:
//   - CalcGeometry, independent of luminaires and of emission: its points,
//     F restricted to the patches some point sees (a work plane never sees
//     the floor below it), and per emitter group g the gathers F R_g (total)
//     and F E_g (straight from the group's emitting surfaces);
//   - per luminaire of the layout served, a PointResponse: D_l (direct, one
//     value per point) and D_l + F B_l (total, RGB; B_l the luminaire's unit
//     radiosity response).
// A relight on the group path combines these (O(points x (groups +
// luminaires))); on the solve path it gathers the solved radiosity and
// emission through F (one GEMM) and adds the luminaires' direct terms.
//
// CalcGeometry depends only on the scene's geometry (stored in the record's
// resource "calc/<name>"); the point responses are derived from it and the
// layout when either changes (a layout edit recomputes those of the
// luminaires it changed, reusing the rest, exactly like the patch
// responses).
//
// Values are immutable once made and shared (shared_ptr<const>): a relight
// in flight keeps answering from the version it started with.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"
#include "server/engine/calc_grid.h"
#include "server/engine/embree_scene.h"
#include "server/engine/point_gather.h"
#include "server/service/served_layout.h"
#include "server/service/served_scene.h"

namespace relight::service {

struct CalcLimits {
  int max_objects = 256;         // per scene
  int64_t max_points = 200'000;  // per object
  double default_surface_offset_m = 0.005;
};

// The points of `object` on `scene` (no factors yet). `where` prefixes
// messages ("put[2] \"desk\""). Errors: INVALID_ARGUMENT naming the field
// (bad name, no shape, non-finite or zero vectors, a zero normal, a work
// plane outside the scene's extent, more than limits.max_points points),
// NOT_FOUND for a surface grid's unknown surface.
StatusOr<engine::CalcGrid> ResolveCalcObject(const v1::CalcObject& object, const std::string& where,
                                             const ServedScene& scene, const CalcLimits& limits);

struct CalcGeometry {
  // What is stored: the object as given, its points (explicit points: areas
  // 0, no cells), the patches some point sees (ascending) and the factors to
  // them (num_points x columns.size(), row-major).
  record::CalcObjectRecord record;
  std::vector<double> weight;  // statistics weights: the cell areas, or 1 per explicit point
  // Per emitter group of the scene (ServedScene::group_names order): m x 3.
  std::vector<std::vector<float>> group_total, group_direct;
  // What computing the factors cost (0 when read from the store).
  double gather_s = 0;
  uint64_t pairs = 0;

  const v1::CalcObject& spec() const { return record.object; }
  const engine::CalcGrid& grid() const { return record.grid; }
  const std::vector<int32_t>& columns() const { return record.columns; }
  const std::vector<float>& factors() const { return record.factors; }
  int num_points() const { return static_cast<int>(record.grid.points.size()); }
  std::size_t resident_bytes() const;
};

// Computes F for `grid` (ResolveCalcObject's) against `occluders` (the
// scene's geometry), keeps the seen columns and gathers the group
// responses. Errors: those of ComputePointFactors.
StatusOr<std::shared_ptr<const CalcGeometry>> ComputeCalcGeometry(
    const ServedScene& scene, const engine::EmbreeScene& occluders, const v1::CalcObject& spec,
    engine::CalcGrid grid, const engine::PointFactorOptions& options = {});

// The geometry of a stored object. DATA_LOSS when sizes or columns do not
// fit the scene.
StatusOr<std::shared_ptr<const CalcGeometry>> CalcGeometryFromStored(
    const ServedScene& scene, record::CalcObjectRecord record);

// One luminaire at unit level (multiplier 1, white) at an object's points.
struct PointResponse {
  std::vector<float> direct;  // m: D_l, lux (white: the same in every channel)
  // D_l + F B_l: m x 3 (`total`), or, where B_l is the same in every channel
  // (a grey scene), m values (`total_grey`, the other empty): a relight then
  // reads 8 bytes per point instead of 16.
  std::vector<float> total;
  std::vector<float> total_grey;
  // The patch response it was computed from: while a layout keeps serving
  // the same one, so is this.
  std::shared_ptr<const LuminaireResponse> source;
  std::size_t bytes() const {
    return (direct.size() + total.size() + total_grey.size()) * sizeof(float);
  }
};

struct ServedCalcObject {
  std::shared_ptr<const CalcGeometry> geometry;
  // One per luminaire of the layout the calculations were made for (same
  // index as ServedLayout::luminaires).
  std::vector<std::shared_ptr<const PointResponse>> luminaires;
  const std::string& name() const { return geometry->spec().name(); }
};

struct ServedCalculations {
  uint64_t layout_version = 0;  // the layout the point responses are for
  std::vector<std::shared_ptr<const ServedCalcObject>> objects;  // by name, unique

  // The object called `name`, or nullptr.
  const ServedCalcObject* Find(std::string_view name) const;
  std::size_t resident_bytes() const;  // geometries and point responses
};

struct CalcEditReport {
  uint32_t recomputed = 0;  // objects whose factors were computed
  uint32_t responses = 0;   // point responses computed (luminaire x object)
  double direct_s = 0;      // luminaires' direct passes at the points
  double gather_s = 0;      // the gathers of their radiosity responses
};

// The object of `geometry` for `layout` (nullptr: none): each luminaire's
// point response, reused from `previous` (the same object for an earlier
// layout, or nullptr) where it was made from the same patch response, else
// computed (one direct pass at the points each, one GEMM for all).
StatusOr<std::shared_ptr<const ServedCalcObject>> ForLayout(
    const engine::EmbreeScene& occluders, std::shared_ptr<const CalcGeometry> geometry,
    const ServedLayout* layout, const ServedCalcObject* previous, CalcEditReport* report);

// The API's description of an object (points, normals, areas and cells only
// with include_points; the PointSet's own arrays likewise).
v1::CalcObjectStatus ToCalcObjectStatus(const CalcGeometry& geometry, bool include_points);

// Every object of `calcs` (nullptr: none).
v1::CalculationsStatus ToCalculationsStatus(const std::string& scene_id,
                                            const ServedCalculations* calcs, bool include_points);

}  // namespace relight::service
