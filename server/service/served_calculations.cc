#include "server/service/served_calculations.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <utility>

#include "server/common/check.h"
#include "server/engine/direct_lighting.h"

namespace relight::service {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

std::size_t Index(int i) { return static_cast<std::size_t>(i); }

bool ValidName(const std::string& name) {
  if (name.empty() || name.size() > 128) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '.' ||
           c == '_' || c == ':' || c == '-';
  });
}

Vec3 FromV1(const v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }

v1::Vec3 ToV1(const Vec3& v) {
  v1::Vec3 out;
  out.set_x(v.x);
  out.set_y(v.y);
  out.set_z(v.z);
  return out;
}

Vec3 Axis(int k) {
  Vec3 v;
  (k == 0 ? v.x : k == 1 ? v.y : v.z) = 1;
  return v;
}

double Coord(const Vec3& v, int k) { return k == 0 ? v.x : k == 1 ? v.y : v.z; }

// The scene's bounding box (of the patch corners).
void Bounds(const ServedScene& scene, Vec3* lo, Vec3* hi) {
  *lo = {INFINITY, INFINITY, INFINITY};
  *hi = {-INFINITY, -INFINITY, -INFINITY};
  for (const engine::Patch& p : scene.mesh.patches) {
    for (const Vec3& c : p.corners_m) {
      *lo = {std::min(lo->x, c.x), std::min(lo->y, c.y), std::min(lo->z, c.z)};
      *hi = {std::max(hi->x, c.x), std::max(hi->y, c.y), std::max(hi->z, c.z)};
    }
  }
}

Status Prefix(const Status& s, const std::string& where) {
  if (s.ok()) return s;
  return Status(s.code(), where + ": " + s.message());
}

StatusOr<engine::CalcGrid> PointSetGrid(const v1::PointSet& ps, const std::string& where,
                                        const CalcLimits& limits) {
  if (ps.positions_m_size() % 3 != 0 || ps.normals_size() != ps.positions_m_size()) {
    return InvalidArgumentError(where + ": points: " + std::to_string(ps.positions_m_size()) +
                                " positions and " + std::to_string(ps.normals_size()) +
                                " normals (3 values per point each)");
  }
  const int m = ps.positions_m_size() / 3;
  if (m == 0) return InvalidArgumentError(where + ": points: no points");
  if (m > limits.max_points) {
    return InvalidArgumentError(where + ": points: " + std::to_string(m) +
                                " points exceed the limit of " + std::to_string(limits.max_points));
  }
  engine::CalcGrid g;
  g.points.resize(Index(m));
  g.area_m2.assign(Index(m), 0.0);
  for (int i = 0; i < m; ++i) {
    const Vec3 p{ps.positions_m(3 * i), ps.positions_m(3 * i + 1), ps.positions_m(3 * i + 2)};
    const Vec3 n{ps.normals(3 * i), ps.normals(3 * i + 1), ps.normals(3 * i + 2)};
    if (!IsFinite(p)) {
      return InvalidArgumentError(where + ": points[" + std::to_string(i) + "]: position " +
                                  p.ToString() + " is not finite");
    }
    if (!IsFinite(n) || !(Length(n) > 1e-9)) {
      return InvalidArgumentError(where + ": points[" + std::to_string(i) + "]: normal " +
                                  n.ToString() + " is zero or not finite");
    }
    g.points[Index(i)] = {p, Normalize(n)};
  }
  return g;
}

StatusOr<engine::CalcGrid> WorkPlaneGrid(const v1::WorkPlane& wp, double spacing,
                                         const std::string& where, const ServedScene& scene) {
  const int up = wp.up() == v1::UP_X ? 0 : wp.up() == v1::UP_Y ? 1 : 2;
  const int a = (up + 1) % 3, b = (up + 2) % 3;  // a x b = up
  const Vec3 ea = Axis(a), eb = Axis(b), eu = Axis(up);
  Vec3 lo, hi;
  Bounds(scene, &lo, &hi);
  const double h = wp.height_m();
  const double tol = 1e-9 * std::max(1.0, Length(hi - lo));
  const char* name = up == 0 ? "x" : up == 1 ? "y" : "z";
  if (!std::isfinite(h) || h < Coord(lo, up) - tol || h > Coord(hi, up) + tol) {
    return InvalidArgumentError(where + ": workplane.height_m " + std::to_string(h) +
                                " is outside the scene (" + std::to_string(Coord(lo, up)) + " to " +
                                std::to_string(Coord(hi, up)) + " m along " + name + ")");
  }
  for (int k = 0; k < wp.area_size(); ++k) {
    if (!std::isfinite(wp.area(k))) {
      return InvalidArgumentError(where + ": workplane.area[" + std::to_string(k) +
                                  "] is not finite");
    }
  }
  StatusOr<engine::CalcGrid> grid = InvalidArgumentError("unreachable");
  if (wp.polygon()) {
    if (wp.area_size() % 2 != 0 || wp.area_size() < 6) {
      return InvalidArgumentError(where +
                                  ": workplane.area: a polygon needs 2 values per vertex "
                                  "and at least 3 vertices, got " +
                                  std::to_string(wp.area_size()) + " values");
    }
    std::vector<Vec3> poly;
    for (int k = 0; k + 1 < wp.area_size(); k += 2) {
      poly.push_back(wp.area(k) * ea + wp.area(k + 1) * eb + h * eu);
    }
    double twice_area = 0;  // signed, in plan: > 0 counter-clockwise seen from above
    for (std::size_t k = 0; k < poly.size(); ++k) {
      const Vec3& p = poly[k];
      const Vec3& q = poly[(k + 1) % poly.size()];
      twice_area += Coord(p, a) * Coord(q, b) - Coord(q, a) * Coord(p, b);
    }
    if (twice_area < 0) std::reverse(poly.begin(), poly.end());  // face up
    grid = engine::PolygonGrid(poly, spacing);
  } else if (wp.area_size() == 0 || wp.area_size() == 4) {
    double a0 = Coord(lo, a), b0 = Coord(lo, b), a1 = Coord(hi, a), b1 = Coord(hi, b);
    if (wp.area_size() == 4) {
      a0 = wp.area(0), b0 = wp.area(1), a1 = wp.area(2), b1 = wp.area(3);
      if (!(a0 < a1) || !(b0 < b1)) {
        return InvalidArgumentError(where + ": workplane.area: need a0 < a1 and b0 < b1, got " +
                                    std::to_string(a0) + "," + std::to_string(b0) + "," +
                                    std::to_string(a1) + "," + std::to_string(b1));
      }
    }
    grid = engine::PlanarGrid(a0 * ea + b0 * eb + h * eu, (a1 - a0) * ea, (b1 - b0) * eb, spacing);
  } else {
    return InvalidArgumentError(where + ": workplane.area: 0 or 4 values (a rectangle), or " +
                                "polygon = true, got " + std::to_string(wp.area_size()));
  }
  if (!grid.ok()) return Prefix(grid.status(), where + ": workplane");
  return grid;
}

// Whether x (on the patch's plane) lies in the convex patch p.
bool InPatch(const engine::Patch& p, const Vec3& x) {
  const int k = p.num_corners;
  for (int c = 0; c < k; ++c) {
    const Vec3& s = p.corners_m[Index(c)];
    const Vec3& t = p.corners_m[Index((c + 1) % k)];
    if (Dot(Cross(t - s, x - s), p.normal) < -1e-9 * Dot(t - s, t - s)) return false;
  }
  return true;
}

StatusOr<engine::CalcGrid> SurfaceGridPoints(const v1::SurfaceGrid& sg, double spacing,
                                             const std::string& where, const ServedScene& scene,
                                             const CalcLimits& limits) {
  int surface = -1;
  for (std::size_t i = 0; i < scene.surfaces.size(); ++i) {
    if (scene.surfaces[i].name == sg.surface()) surface = static_cast<int>(i);
  }
  if (surface < 0) {
    return NotFoundError(where + ": surface.surface \"" + sg.surface() + "\" is not in scene " +
                         scene.id);
  }
  const double offset = sg.has_offset_m() ? sg.offset_m() : limits.default_surface_offset_m;
  if (!std::isfinite(offset) || offset < 0) {
    return InvalidArgumentError(where + ": surface.offset_m " + std::to_string(offset) +
                                " is negative or not finite");
  }
  std::map<int, std::vector<const engine::Patch*>> faces;
  for (const engine::Patch& p : scene.mesh.patches) {
    if (p.surface == surface) faces[p.face].push_back(&p);
  }
  // Each face's rectangle in its plane (u along its first patch's first edge).
  struct Frame {
    Vec3 origin, eu, ev, n;
    double lu, lv;
  };
  std::vector<Frame> frames;
  double longest = 0;
  for (const auto& [face, patches] : faces) {
    const engine::Patch& first = *patches.front();
    Frame f;
    f.n = first.normal;
    Vec3 e = first.corners_m[1] - first.corners_m[0];
    e = e - Dot(e, f.n) * f.n;
    f.eu = Normalize(e);
    f.ev = Cross(f.n, f.eu);
    double u0 = INFINITY, u1 = -INFINITY, v0 = INFINITY, v1 = -INFINITY;
    for (const engine::Patch* p : patches) {
      for (int c = 0; c < p->num_corners; ++c) {
        const Vec3 d = p->corners_m[Index(c)] - first.corners_m[0];
        u0 = std::min(u0, Dot(d, f.eu));
        u1 = std::max(u1, Dot(d, f.eu));
        v0 = std::min(v0, Dot(d, f.ev));
        v1 = std::max(v1, Dot(d, f.ev));
      }
    }
    f.origin = first.corners_m[0] + u0 * f.eu + v0 * f.ev;
    f.lu = u1 - u0;
    f.lv = v1 - v0;
    longest = std::max({longest, f.lu, f.lv});
    frames.push_back(f);
  }
  const double p = spacing > 0 ? spacing : engine::En12464GridSpacing(longest);
  engine::CalcGrid out;
  out.spacing_m = p;
  std::size_t k = 0;
  for (const auto& [face, patches] : faces) {
    const Frame& f = frames[k++];
    StatusOr<engine::CalcGrid> g = engine::PlanarGrid(f.origin, f.lu * f.eu, f.lv * f.ev, p);
    if (!g.ok()) return Prefix(g.status(), where + ": surface face " + std::to_string(face));
    if (faces.size() == 1) {
      out.nu = g->nu, out.nv = g->nv, out.cell_u_m = g->cell_u_m, out.cell_v_m = g->cell_v_m;
      out.origin_m = g->origin_m + offset * f.n, out.u_dir = g->u_dir, out.v_dir = g->v_dir;
    }
    for (std::size_t i = 0; i < g->points.size(); ++i) {
      const Vec3 x = g->points[i].position_m;
      if (std::none_of(patches.begin(), patches.end(),
                       [&](const engine::Patch* q) { return InPatch(*q, x); })) {
        continue;
      }
      out.points.push_back({x + offset * f.n, f.n});
      out.area_m2.push_back(g->area_m2[i]);
      if (faces.size() == 1) out.cell.push_back(g->cell[i]);
      if (static_cast<int64_t>(out.points.size()) > limits.max_points) {
        return InvalidArgumentError(where + ": surface grid has more than " +
                                    std::to_string(limits.max_points) + " points");
      }
    }
  }
  if (out.points.empty()) {
    return InvalidArgumentError(where + ": surface \"" + sg.surface() + "\" has no patches");
  }
  return out;
}

// Per group: the gathers F R_g and F E_g (m x 3 each), one GEMM for all.
Status GatherGroups(const ServedScene& scene, CalcGeometry* g) {
  const std::size_t groups = scene.group_names.size();
  g->group_total.assign(groups, {});
  g->group_direct.assign(groups, {});
  if (groups == 0) return OkStatus();
  CHECK_EQ(scene.group_responses.size(), groups);
  const std::vector<float> emissions = GroupEmissions(scene);
  const std::size_t n3 = 3 * Index(scene.num_patches()), k = g->record.columns.size(),
                    width = 6 * groups, m = Index(g->num_points());
  std::vector<float> values(k * width);
  for (std::size_t r = 0; r < k; ++r) {
    const std::size_t j = Index(g->record.columns[r]);
    for (std::size_t q = 0; q < groups; ++q) {
      for (std::size_t c = 0; c < 3; ++c) {
        values[r * width + 3 * q + c] = scene.group_responses[q][3 * j + c];
        values[r * width + 3 * (groups + q) + c] = emissions[q * n3 + 3 * j + c];
      }
    }
  }
  std::vector<float> out(m * width);
  RELIGHT_RETURN_IF_ERROR(engine::GatherInto(g->record.factors, g->num_points(),
                                             static_cast<int>(k), values, static_cast<int>(width),
                                             out));
  for (std::size_t q = 0; q < groups; ++q) {
    g->group_total[q].resize(3 * m);
    g->group_direct[q].resize(3 * m);
    for (std::size_t i = 0; i < m; ++i) {
      for (std::size_t c = 0; c < 3; ++c) {
        g->group_total[q][3 * i + c] = out[i * width + 3 * q + c];
        g->group_direct[q][3 * i + c] = out[i * width + 3 * (groups + q) + c];
      }
    }
  }
  return OkStatus();
}

void FillWeights(CalcGeometry* g) {
  const bool explicit_points = g->record.object.shape_case() == v1::CalcObject::kPoints;
  g->weight = explicit_points ? std::vector<double>(g->record.grid.points.size(), 1.0)
                              : g->record.grid.area_m2;
}

}  // namespace

StatusOr<engine::CalcGrid> ResolveCalcObject(const v1::CalcObject& object, const std::string& where,
                                             const ServedScene& scene, const CalcLimits& limits) {
  if (!ValidName(object.name())) {
    return InvalidArgumentError(where + ": name \"" + object.name() +
                                "\" must be 1 to 128 characters from [0-9A-Za-z._:-]");
  }
  const double spacing = object.spacing_m();
  if (!std::isfinite(spacing) || spacing < 0) {
    return InvalidArgumentError(where + ": spacing_m " + std::to_string(spacing) +
                                " is negative or not finite");
  }
  StatusOr<engine::CalcGrid> grid = InvalidArgumentError(where + ": no shape");
  switch (object.shape_case()) {
    case v1::CalcObject::kPoints:
      if (object.has_normal()) {
        return InvalidArgumentError(where + ": normal: explicit points carry their own normals");
      }
      grid = PointSetGrid(object.points(), where, limits);
      break;
    case v1::CalcObject::kWorkplane:
      grid = WorkPlaneGrid(object.workplane(), spacing, where, scene);
      break;
    case v1::CalcObject::kPlane: {
      const v1::PlaneGrid& pg = object.plane();
      grid = engine::PlanarGrid(FromV1(pg.origin_m()), FromV1(pg.u_m()), FromV1(pg.v_m()), spacing);
      if (!grid.ok()) return Prefix(grid.status(), where + ": plane");
      break;
    }
    case v1::CalcObject::kSurface:
      grid = SurfaceGridPoints(object.surface(), spacing, where, scene, limits);
      break;
    case v1::CalcObject::SHAPE_NOT_SET:
      return InvalidArgumentError(where + ": no shape (points, workplane, plane or surface)");
  }
  if (!grid.ok()) return grid.status();
  if (static_cast<int64_t>(grid->points.size()) > limits.max_points) {
    return InvalidArgumentError(where + ": " + std::to_string(grid->points.size()) +
                                " points exceed the limit of " + std::to_string(limits.max_points) +
                                " (a coarser spacing_m, or a smaller area)");
  }
  if (grid->points.empty()) return InvalidArgumentError(where + ": the grid has no points");
  if (object.has_normal()) {
    const Vec3 n = FromV1(object.normal());
    if (!IsFinite(n) || !(Length(n) > 1e-9)) {
      return InvalidArgumentError(where + ": normal " + n.ToString() + " is zero or not finite");
    }
    for (engine::CalcPoint& p : grid->points) p.normal = Normalize(n);
  }
  return grid;
}

std::size_t CalcGeometry::resident_bytes() const {
  const engine::CalcGrid& g = record.grid;
  std::size_t b = record.factors.size() * sizeof(float) + record.columns.size() * sizeof(int32_t) +
                  g.points.size() * (sizeof(engine::CalcPoint) + 2 * sizeof(double)) +
                  g.cell.size() * sizeof(uint32_t);
  for (const auto& v : group_total) b += v.size() * sizeof(float);
  for (const auto& v : group_direct) b += v.size() * sizeof(float);
  return b;
}

StatusOr<std::shared_ptr<const CalcGeometry>> ComputeCalcGeometry(
    const ServedScene& scene, const engine::EmbreeScene& occluders, const v1::CalcObject& spec,
    engine::CalcGrid grid, const engine::PointFactorOptions& options) {
  auto g = std::make_shared<CalcGeometry>();
  g->record.object = spec;
  g->record.grid = std::move(grid);
  engine::PointFactorStats stats;
  RELIGHT_ASSIGN_OR_RETURN(g->record.factors,
                           engine::ComputePointFactors(occluders, scene.mesh, g->record.grid.points,
                                                       options, {}, &stats));
  const auto t0 = Clock::now();
  g->record.columns = engine::SeenColumns(g->record.factors, g->num_points(), scene.num_patches());
  engine::KeepColumns(&g->record.factors, g->num_points(), scene.num_patches(), g->record.columns);
  FillWeights(g.get());
  RELIGHT_RETURN_IF_ERROR(GatherGroups(scene, g.get()));
  g->gather_s = stats.seconds + Seconds(Clock::now() - t0);
  g->pairs = static_cast<uint64_t>(stats.pairs);
  return std::shared_ptr<const CalcGeometry>(std::move(g));
}

StatusOr<std::shared_ptr<const CalcGeometry>> CalcGeometryFromStored(
    const ServedScene& scene, record::CalcObjectRecord record) {
  const v1::CalcObject& spec = record.object;
  const engine::CalcGrid& grid = record.grid;
  const std::vector<int32_t>& columns = record.columns;
  const std::vector<float>& factors = record.factors;
  const std::size_t m = grid.points.size();
  if (factors.size() != m * columns.size() || grid.area_m2.size() != m) {
    return DataLossError("calculation object \"" + spec.name() + "\": " +
                         std::to_string(factors.size()) + " factors for " + std::to_string(m) +
                         " points x " + std::to_string(columns.size()) + " columns");
  }
  for (std::size_t k = 0; k < columns.size(); ++k) {
    if (columns[k] < 0 || columns[k] >= scene.num_patches() ||
        (k > 0 && columns[k] <= columns[k - 1])) {
      return DataLossError("calculation object \"" + spec.name() + "\": column " +
                           std::to_string(k) + " out of order or range");
    }
  }
  auto g = std::make_shared<CalcGeometry>();
  g->record = std::move(record);
  FillWeights(g.get());
  RELIGHT_RETURN_IF_ERROR(GatherGroups(scene, g.get()));
  return std::shared_ptr<const CalcGeometry>(std::move(g));
}

const ServedCalcObject* ServedCalculations::Find(std::string_view name) const {
  auto it = std::lower_bound(objects.begin(), objects.end(), name,
                             [](const std::shared_ptr<const ServedCalcObject>& o,
                                std::string_view n) { return o->name() < n; });
  return it != objects.end() && (*it)->name() == name ? it->get() : nullptr;
}

std::size_t ServedCalculations::resident_bytes() const {
  std::size_t b = 0;
  for (const auto& o : objects) {
    b += o->geometry->resident_bytes();
    for (const auto& r : o->luminaires) b += r->bytes();
  }
  return b;
}

StatusOr<std::shared_ptr<const ServedCalcObject>> ForLayout(
    const engine::EmbreeScene& occluders, std::shared_ptr<const CalcGeometry> geometry,
    const ServedLayout* layout, const ServedCalcObject* previous, CalcEditReport* report) {
  auto out = std::make_shared<ServedCalcObject>();
  out->geometry = std::move(geometry);
  const CalcGeometry& g = *out->geometry;
  if (layout == nullptr || layout->luminaires.empty()) {
    return std::shared_ptr<const ServedCalcObject>(std::move(out));
  }
  std::map<const LuminaireResponse*, std::shared_ptr<const PointResponse>> known;
  if (previous != nullptr && previous->geometry == out->geometry) {
    for (const auto& r : previous->luminaires) known[r->source.get()] = r;
  }
  out->luminaires.resize(layout->luminaires.size());
  std::vector<std::size_t> todo;
  for (std::size_t l = 0; l < layout->luminaires.size(); ++l) {
    auto it = known.find(layout->luminaires[l].response.get());
    if (it != known.end()) {
      out->luminaires[l] = it->second;
    } else {
      todo.push_back(l);
    }
  }
  if (todo.empty()) return std::shared_ptr<const ServedCalcObject>(std::move(out));
  const std::size_t m = Index(g.num_points()), k = g.columns().size(), width = 3 * todo.size();
  auto t0 = Clock::now();
  std::vector<std::vector<float>> direct;
  for (std::size_t l : todo) {
    const ServedLuminaire& lum = layout->luminaires[l];
    RELIGHT_ASSIGN_OR_RETURN(std::vector<float> d,
                             engine::DirectIlluminanceAtPoints(occluders, g.grid().points,
                                                               *lum.photometry, lum.pose, 1.0));
    direct.push_back(std::move(d));
  }
  report->direct_s += Seconds(Clock::now() - t0);
  t0 = Clock::now();
  std::vector<float> values(k * width), gathered(m * width);
  for (std::size_t r = 0; r < k; ++r) {
    const std::size_t j = Index(g.columns()[r]);
    for (std::size_t t = 0; t < todo.size(); ++t) {
      const std::vector<float>& b = layout->luminaires[todo[t]].response->radiosity;
      for (std::size_t c = 0; c < 3; ++c) values[r * width + 3 * t + c] = b[3 * j + c];
    }
  }
  RELIGHT_RETURN_IF_ERROR(engine::GatherInto(g.factors(), g.num_points(), static_cast<int>(k),
                                             values, static_cast<int>(width), gathered));
  for (std::size_t t = 0; t < todo.size(); ++t) {
    auto r = std::make_shared<PointResponse>();
    r->source = layout->luminaires[todo[t]].response;
    const std::vector<float>& b = layout->luminaires[todo[t]].response->radiosity;
    bool grey = true;
    for (std::size_t v = 0; grey && v < b.size(); v += 3)
      grey = b[v] == b[v + 1] && b[v] == b[v + 2];
    if (grey) {  // every channel's gather is channel 0's
      r->total_grey.resize(m);
      for (std::size_t i = 0; i < m; ++i)
        r->total_grey[i] = direct[t][i] + gathered[i * width + 3 * t];
    } else {
      r->total.resize(3 * m);
      for (std::size_t i = 0; i < m; ++i) {
        for (std::size_t c = 0; c < 3; ++c) {
          r->total[3 * i + c] = direct[t][i] + gathered[i * width + 3 * t + c];
        }
      }
    }
    r->direct = std::move(direct[t]);
    out->luminaires[todo[t]] = std::move(r);
  }
  report->gather_s += Seconds(Clock::now() - t0);
  report->responses += static_cast<uint32_t>(todo.size());
  return std::shared_ptr<const ServedCalcObject>(std::move(out));
}

v1::CalcObjectStatus ToCalcObjectStatus(const CalcGeometry& g, bool include_points) {
  v1::CalcObjectStatus s;
  *s.mutable_object() = g.spec();
  if (!include_points && s.object().has_points()) {
    s.mutable_object()->mutable_points()->clear_positions_m();
    s.mutable_object()->mutable_points()->clear_normals();
  }
  s.set_num_points(static_cast<uint32_t>(g.grid().points.size()));
  double area = 0;
  for (double a : g.grid().area_m2) area += a;
  s.set_area_m2(area);
  s.set_nu(static_cast<uint32_t>(g.grid().nu));
  s.set_nv(static_cast<uint32_t>(g.grid().nv));
  s.set_spacing_m(g.grid().spacing_m);
  s.set_cell_u_m(g.grid().cell_u_m);
  s.set_cell_v_m(g.grid().cell_v_m);
  *s.mutable_origin_m() = ToV1(g.grid().origin_m);
  *s.mutable_u_dir() = ToV1(g.grid().u_dir);
  *s.mutable_v_dir() = ToV1(g.grid().v_dir);
  if (include_points) {
    for (std::size_t i = 0; i < g.grid().points.size(); ++i) {
      const engine::CalcPoint& p = g.grid().points[i];
      s.add_positions_m(p.position_m.x);
      s.add_positions_m(p.position_m.y);
      s.add_positions_m(p.position_m.z);
      s.add_normals(p.normal.x);
      s.add_normals(p.normal.y);
      s.add_normals(p.normal.z);
      s.add_areas_m2(g.grid().area_m2[i]);
    }
    s.mutable_cells()->Add(g.grid().cell.begin(), g.grid().cell.end());
  }
  s.set_gather_s(g.gather_s);
  s.set_pairs(g.pairs);
  s.set_patches_seen(static_cast<uint32_t>(g.columns().size()));
  return s;
}

v1::CalculationsStatus ToCalculationsStatus(const std::string& scene_id,
                                            const ServedCalculations* calcs, bool include_points) {
  v1::CalculationsStatus s;
  s.set_scene_id(scene_id);
  if (calcs == nullptr) return s;
  for (const auto& o : calcs->objects) {
    *s.add_objects() = ToCalcObjectStatus(*o->geometry, include_points);
  }
  return s;
}

}  // namespace relight::service
