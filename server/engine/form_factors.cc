#include "server/engine/form_factors.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <new>
#include <numeric>
#include <thread>
#include <vector>

#include "server/common/check.h"
#include "server/engine/embree_scene.h"
#include "server/engine/jitter.h"
#include "server/engine/parallel.h"

namespace relight::engine {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Faces beyond this count make the per-patch side bitsets too big to test per
// pair (16 words); such scenes trace rays for every facing pair instead.
constexpr int kMaxCullFaces = 1024;
// Rays per rtcOccluded1M call: large enough to amortize the call (1024 and
// 4096 measured the same), small enough (50 KB) to stay in L2 and keep the
// per-thread buffers small next to G.
constexpr std::size_t kFlushRays = 1024;
// Adaptive near-pair integration (CouplingJob::Unoccluded): a source piece
// is split while its diameter exceeds kNearSplit times its distance to the
// other patch's edges, at most kNearMaxDepth times (pieces 1/64 of the patch
// across). Depth-first with an explicit stack of at most 3 pieces per level
// plus one. Measured on a panel 1 cm under its ceiling (the energy-balance
// test): 2 gives the converged balance (1 and 0.5 the same to 1e-5, 4 loses
// 1.7 % more) for 40 % more form-factor time than no splitting on the
// 2000-patch Cornell box (docs/scene.md).
constexpr double kNearSplit = 2.0;
constexpr int kNearMaxDepth = 6;

struct Box {
  Vec3 lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
  void Add(Vec3 p) {
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
  }
  bool Overlaps(const Box& b) const {
    return lo.x <= b.hi.x && b.lo.x <= hi.x && lo.y <= b.hi.y && b.lo.y <= hi.y && lo.z <= b.hi.z &&
           b.lo.z <= hi.z;
  }
};

struct PatchGeom {
  std::array<Vec3, 4> c;  // corners (triangles: c[3] == c[2])
  int m = 4;
  Vec3 n;
  double d = 0;  // plane offset n . x
  double area = 0;
  Vec3 centroid;
  double diameter = 0;
  bool parallelogram = false;  // constant Jacobian: samples uniform in (u, v) are uniform in area
};

// One quadrature rule on [0,1]: Gauss-Legendre, exact for degree 2k-1.
struct Rule1D {
  int k;
  double x[8];
  double w[8];
};

Rule1D GaussRule(int k) {
  // Nodes and weights on [-1, 1] by Newton iteration on the Legendre
  // polynomial P_k (Golub-Welsch would be overkill for k <= 8).
  Rule1D r{k, {}, {}};
  for (int i = 0; i < k; ++i) {
    double z = std::cos(kPi * (i + 0.75) / (k + 0.5));
    double dp = 1;
    for (int it = 0; it < 100; ++it) {
      double p1 = 1, p2 = 0;  // P_j, P_{j-1}
      for (int j = 1; j <= k; ++j) {
        const double p3 = p2;
        p2 = p1;
        p1 = ((2 * j - 1) * z * p2 - (j - 1) * p3) / j;
      }
      dp = k * (z * p1 - p2) / (z * z - 1);
      const double dz = p1 / dp;
      z -= dz;
      if (std::abs(dz) < 1e-15) break;
    }
    r.x[i] = 0.5 * (1 - z);
    r.w[i] = 1.0 / ((1 - z * z) * dp * dp);  // 2 / ((1 - z^2) P_k'^2), halved for [0, 1]
  }
  return r;
}

Vec3 Bilinear(const PatchGeom& p, double u, double v) {
  return ((1 - u) * (1 - v)) * p.c[0] + (u * (1 - v)) * p.c[1] + (u * v) * p.c[2] +
         ((1 - u) * v) * p.c[3];
}

double Jacobian(const PatchGeom& p, double u, double v) {
  const Vec3 pu = (1 - v) * (p.c[1] - p.c[0]) + v * (p.c[2] - p.c[3]);
  const Vec3 pv = (1 - u) * (p.c[3] - p.c[0]) + u * (p.c[2] - p.c[1]);
  return Length(Cross(pu, pv));
}

struct QuadPoint {
  Vec3 x;
  double w;
};

// Sutherland-Hodgman against n . (y - x) >= 0; out has room for m + 1.
int ClipToHemisphere(Vec3 x, Vec3 n, const Vec3* p, int m, Vec3* out) {
  int k = 0;
  for (int a = 0; a < m; ++a) {
    const Vec3 pa = p[a], pb = p[(a + 1) % m];
    const double ha = Dot(n, pa - x), hb = Dot(n, pb - x);
    if (ha >= 0) out[k++] = pa;
    if ((ha >= 0) != (hb >= 0)) out[k++] = pa + (ha / (ha - hb)) * (pb - pa);
  }
  return k;
}

// The source of a pair: the smaller patch (the outer quadrature is then on
// the patch where it is most accurate). Ties go by centroid, never by index,
// so the choice, and G_ij bit for bit, depends on the two patches only and
// not on their order in the mesh.
bool SourceFirst(const PatchGeom& a, const PatchGeom& b) {
  if (a.area != b.area) return a.area < b.area;
  if (a.centroid.x != b.centroid.x) return a.centroid.x < b.centroid.x;
  if (a.centroid.y != b.centroid.y) return a.centroid.y < b.centroid.y;
  return a.centroid.z < b.centroid.z;
}

Status CheckOptions(const FormFactorOptions& o) {
  if (o.visibility_grid < 1 || o.visibility_grid > 16) {
    return InvalidArgumentError("form factors: visibility_grid " +
                                std::to_string(o.visibility_grid) + " not in [1, 16]");
  }
  if (o.near_points < 1 || o.near_points > 8) {
    return InvalidArgumentError("form factors: near_points " + std::to_string(o.near_points) +
                                " not in [1, 8]");
  }
  if (!(o.near_ratio >= 0) || !(o.far_ratio >= o.near_ratio) || !std::isfinite(o.far_ratio)) {
    return InvalidArgumentError("form factors: need 0 <= near_ratio <= far_ratio < inf");
  }
  if (o.num_threads < 0) return InvalidArgumentError("form factors: num_threads < 0");
  return OkStatus();
}

// The occlusion ray from x to y (both lifted off their surfaces): tfar = 1
// ends it at y, so reaching y means unoccluded.
RTCRay SegmentRay(const std::array<float, 3>& x, const std::array<float, 3>& y) {
  RTCRay r;
  r.org_x = x[0];
  r.org_y = x[1];
  r.org_z = x[2];
  r.dir_x = y[0] - x[0];
  r.dir_y = y[1] - x[1];
  r.dir_z = y[2] - x[2];
  r.tnear = 0.0f;
  r.tfar = 1.0f;
  r.time = 0.0f;
  r.mask = 0xffffffffu;
  r.id = 0;
  r.flags = 0;
  return r;
}

// A visibility sample: the point of cell `cell` of a k x k grid on q's
// parameter square, jittered by the hash h within the middle `width` of the
// cell (on a triangle, area-uniform on its collapsed quad); `density` is
// proportional to the area per parameter area there (so a weight times it
// is per area), 1 where that is constant (parallelograms, and triangles,
// whose remap makes their samples area-uniform).
struct Sample {
  Vec3 x;
  double density;
};

Sample StratifiedSample(const PatchGeom& q, int k, int cell, uint64_t h, double width) {
  const double margin = 0.5 * (1 - width);
  const int cx = cell % k, cy = cell / k;
  const double u = (cx + margin + width * Unit(h)) / k;
  double v = (cy + margin + width * Unit(SplitMix(h))) / k;
  if (q.m == 3) v = 1 - std::sqrt(1 - v);
  return {Bilinear(q, u, v), q.m == 3 || q.parallelogram ? 1.0 : Jacobian(q, u, v)};
}

std::array<float, 3> ToFloat(Vec3 x) {
  return {static_cast<float>(x.x), static_cast<float>(x.y), static_cast<float>(x.z)};
}

// A hash of a point's coordinates' bits, chained onto h.
uint64_t HashPoint(uint64_t h, Vec3 x) {
  for (const double c : {x.x, x.y, x.z}) {
    uint64_t bits;
    std::memcpy(&bits, &c, sizeof(bits));
    h = SplitMix(h ^ bits);
  }
  return h;
}

// A square [u0, u0 + h] x [v0, v0 + h] of a source patch's parameter
// square, `depth` splits down from the whole.
struct Piece {
  double u0, v0, h;
  int depth;
};

// One worker's scratch for the rays of a row (kept per chunk of rows).
struct RowBuffers {
  std::vector<RTCRay> rays;         // first pass, rays_per_pair per queued pair
  std::vector<int> pair;            // queued pairs' columns j
  std::vector<double> pending;      // their unoccluded G
  std::vector<RTCRay> rays2;        // second pass for partly occluded pairs
  std::vector<double> weights2;     // their kernel weights
  std::vector<std::size_t> refine;  // their queued indices
  std::vector<Piece> pieces;        // a near pair's source pieces
  std::vector<RTCRay> rays3;        // a near pair's rays from its pieces
};

class CouplingJob {
 public:
  CouplingJob(const Scene& scene, const Mesh& mesh, const FormFactorOptions& options, RTCScene rtc)
      : scene_(scene), mesh_(mesh), o_(options), rtc_(rtc) {}

  void Prepare();
  // Row i's pairs with columns [j0, j1), j1 <= i: out[j - j0] = G(i, j).
  // Every entry is the pair's own estimate (it depends on i and j only, not
  // on which other pairs share the call), so ComputeCoupling's whole rows and
  // CouplingBlocks' pieces of rows are the same numbers bit for bit.
  void RowSegment(int i, int j0, int j1, std::span<float> row, RowBuffers& buffers);

  std::atomic<int64_t> facing{0}, traced{0}, refined{0}, rays_traced{0};

 private:
  double PointFactor(const PatchGeom& ps, const PatchGeom& po, bool clip, Vec3 x) const;
  bool Clips(const PatchGeom& ps, const PatchGeom& po) const;
  bool Near(int i, int j) const;
  double PieceIntegral(const PatchGeom& ps, const PatchGeom& po, bool clip, const Rule1D& r,
                       const Piece& q) const;
  void NearPieces(const PatchGeom& ps, const PatchGeom& po, int min_depth,
                  std::vector<Piece>* out) const;
  // `pieces`: scratch for near pairs.
  double Unoccluded(int s, int o, std::vector<Piece>* pieces) const;
  double NearWithVisibility(int s, int o, RowBuffers& b);
  bool MayOcclude(int i, int j) const;
  void AddRays(int i, int j, std::vector<RTCRay>& rays) const;
  void AddRefineRays(int i, int j, RowBuffers& b) const;
  double RefinedVisibility(std::size_t q, const RowBuffers& b) const;
  void Trace(std::vector<RTCRay>& rays);
  int Visible(const std::vector<RTCRay>& rays, std::size_t pair) const;
  // Traces the queued pairs of row i; out[j - j0] = G(i, j).
  void Flush(int i, int j0, std::span<float> out, RowBuffers& b);

  const Scene& scene_;
  const Mesh& mesh_;
  const FormFactorOptions& o_;
  RTCScene rtc_;
  int n_ = 0;
  int rays_per_pair_ = 0;
  double tol_ = 0;     // plane-side tolerance, m
  double offset_ = 0;  // ray endpoints lifted off their surfaces, m
  Rule1D mid_{}, near_{};
  std::vector<PatchGeom> g_;
  // rays_per_pair_ points per patch, in float: Embree's precision, and half
  // the memory (the form-factor stage must stay within 1.2x of G's size).
  std::vector<std::array<float, 3>> samples_;
  bool cull_ = false;
  int words_ = 0;
  // words_ per patch: bit f set when some corner is strictly in front of
  // (behind) face f's plane.
  std::vector<uint64_t> front_, back_;
  std::vector<Box> face_box_;
};

void CouplingJob::Prepare() {
  n_ = mesh_.num_patches();
  rays_per_pair_ = o_.visibility_grid * o_.visibility_grid;
  Box scene_box;
  for (const Vec3& v : scene_.vertices_m) scene_box.Add(v);
  const double diag = Length(scene_box.hi - scene_box.lo);
  // 1e-9 of the scene: far above double rounding of the mesher's grid points,
  // far below any real gap between surfaces.
  tol_ = 1e-9 * diag;
  // Embree works in float (about 6e-8 relative): lift ray endpoints by 1e-5
  // of the scene so they never start inside their own triangle.
  offset_ = 1e-5 * diag;
  mid_ = GaussRule(2);
  near_ = GaussRule(o_.near_points);

  g_.resize(static_cast<std::size_t>(n_));
  for (int i = 0; i < n_; ++i) {
    const Patch& p = mesh_.patches[static_cast<std::size_t>(i)];
    PatchGeom& q = g_[static_cast<std::size_t>(i)];
    q.c = p.corners_m;
    q.m = p.num_corners;
    q.n = p.normal;
    q.d = Dot(p.normal, p.centroid_m);
    q.area = p.area_m2;
    q.centroid = p.centroid_m;
    q.parallelogram = q.m == 4 && Length(q.c[0] + q.c[2] - q.c[1] - q.c[3]) <= tol_;
    for (int a = 0; a < 4; ++a) {
      for (int b = a + 1; b < 4; ++b) {
        q.diameter = std::max(q.diameter, Length(q.c[static_cast<std::size_t>(a)] -
                                                 q.c[static_cast<std::size_t>(b)]));
      }
    }
  }

  // Stratified, jittered visibility samples; the jitter is a hash of the
  // patch and cell so results are deterministic.
  const int k = o_.visibility_grid;
  samples_.resize(static_cast<std::size_t>(n_) * static_cast<std::size_t>(rays_per_pair_));
  for (int i = 0; i < n_; ++i) {
    const PatchGeom& q = g_[static_cast<std::size_t>(i)];
    for (int cell = 0; cell < rays_per_pair_; ++cell) {
      const uint64_t h = SplitMix((uint64_t(i) << 16) ^ uint64_t(cell));
      // Jitter within the middle 80% of the cell: keeps points off the
      // patch edges, where rays would graze neighbouring faces.
      const Sample x = StratifiedSample(q, k, cell, h, 0.8);
      samples_[static_cast<std::size_t>(i * rays_per_pair_ + cell)] = ToFloat(x.x + offset_ * q.n);
    }
  }

  const int num_faces = static_cast<int>(scene_.faces.size());
  cull_ = num_faces <= kMaxCullFaces;
  if (cull_) {
    words_ = (num_faces + 63) / 64;
    front_.assign(static_cast<std::size_t>(n_) * static_cast<std::size_t>(words_), 0);
    back_.assign(front_.size(), 0);
    face_box_.resize(static_cast<std::size_t>(num_faces));
    std::vector<Vec3> fn(static_cast<std::size_t>(num_faces));
    std::vector<double> fd(fn.size());
    for (int f = 0; f < num_faces; ++f) {
      const Face& face = scene_.faces[static_cast<std::size_t>(f)];
      Vec3 v[4];
      for (int a = 0; a < face.num_vertices; ++a) {
        v[a] =
            scene_.vertices_m[static_cast<std::size_t>(face.vertex[static_cast<std::size_t>(a)])];
        face_box_[static_cast<std::size_t>(f)].Add(v[a]);
      }
      Box& b = face_box_[static_cast<std::size_t>(f)];
      b.lo = b.lo - Vec3{tol_, tol_, tol_};
      b.hi = b.hi + Vec3{tol_, tol_, tol_};
      fn[static_cast<std::size_t>(f)] = Normalize(NewellNormal(v, face.num_vertices));
      fd[static_cast<std::size_t>(f)] = Dot(fn[static_cast<std::size_t>(f)], v[0]);
    }
    for (int i = 0; i < n_; ++i) {
      const PatchGeom& q = g_[static_cast<std::size_t>(i)];
      for (int f = 0; f < num_faces; ++f) {
        bool front = false, back = false;
        for (int a = 0; a < q.m; ++a) {
          const double s = Dot(fn[static_cast<std::size_t>(f)], q.c[static_cast<std::size_t>(a)]) -
                           fd[static_cast<std::size_t>(f)];
          front |= s > tol_;
          back |= s < -tol_;
        }
        const std::size_t w = static_cast<std::size_t>(i * words_ + f / 64);
        const uint64_t bit = uint64_t{1} << (f % 64);
        if (front) front_[w] |= bit;
        if (back) back_[w] |= bit;
      }
    }
  }
}

// A face can block a segment between the patches only if the two patches
// have corners strictly on opposite sides of its plane and its box overlaps
// the box of the pair.
bool CouplingJob::MayOcclude(int i, int j) const {
  if (!cull_) return true;
  const uint64_t* fi = &front_[static_cast<std::size_t>(i * words_)];
  const uint64_t* bi = &back_[static_cast<std::size_t>(i * words_)];
  const uint64_t* fj = &front_[static_cast<std::size_t>(j * words_)];
  const uint64_t* bj = &back_[static_cast<std::size_t>(j * words_)];
  // The pair's box only when some plane separates the patches: most pairs
  // stop at the bit test, and not storing boxes keeps memory near G's.
  Box pair;
  bool have_box = false;
  for (int w = 0; w < words_; ++w) {
    uint64_t m = (fi[w] & bj[w]) | (bi[w] & fj[w]);
    while (m != 0) {
      const int f = w * 64 + __builtin_ctzll(m);
      m &= m - 1;
      if (!have_box) {
        for (const Vec3& c : g_[static_cast<std::size_t>(i)].c) pair.Add(c);
        for (const Vec3& c : g_[static_cast<std::size_t>(j)].c) pair.Add(c);
        have_box = true;
      }
      if (face_box_[static_cast<std::size_t>(f)].Overlaps(pair)) return true;
    }
  }
  return false;
}

// The distance from x to the nearest point of polygon p's edges.
double DistanceToEdges(Vec3 x, const PatchGeom& p) {
  double best = INFINITY;
  for (int a = 0; a < p.m; ++a) {
    const Vec3 pa = p.c[static_cast<std::size_t>(a)];
    const Vec3 e = p.c[static_cast<std::size_t>((a + 1) % p.m)] - pa;
    const double ee = Dot(e, e);
    const double t = ee > 0 ? std::clamp(Dot(x - pa, e) / ee, 0.0, 1.0) : 0.0;
    best = std::min(best, Length(x - (pa + t * e)));
  }
  return best;
}

// The point factor F(x -> o) for x on s (0 when x is behind o), clipped to
// x's hemisphere when o reaches below s's plane (`clip`).
double CouplingJob::PointFactor(const PatchGeom& ps, const PatchGeom& po, bool clip, Vec3 x) const {
  if (Dot(po.n, x) - po.d <= tol_) return 0.0;  // x is behind o: o shows x its back
  if (!clip) return PointToPolygonFactor(x, ps.n, po.c.data(), po.m);
  Vec3 clipped[5];
  const int k = ClipToHemisphere(x, ps.n, po.c.data(), po.m, clipped);
  return k >= 3 ? PointToPolygonFactor(x, ps.n, clipped, k) : 0.0;
}

bool CouplingJob::Clips(const PatchGeom& ps, const PatchGeom& po) const {
  double lo = INFINITY;
  for (int a = 0; a < po.m; ++a)
    lo = std::min(lo, Dot(ps.n, po.c[static_cast<std::size_t>(a)]) - ps.d);
  return lo < 0;
}

bool CouplingJob::Near(int i, int j) const {
  const PatchGeom& a = g_[static_cast<std::size_t>(i)];
  const PatchGeom& b = g_[static_cast<std::size_t>(j)];
  return Length(a.centroid - b.centroid) < o_.near_ratio * std::max(a.diameter, b.diameter);
}

// The rule r over the source piece q: integral of F(x -> o) dA_x there.
double CouplingJob::PieceIntegral(const PatchGeom& ps, const PatchGeom& po, bool clip,
                                  const Rule1D& r, const Piece& q) const {
  double sum = 0;
  for (int a = 0; a < r.k; ++a) {
    for (int b = 0; b < r.k; ++b) {
      const double u = q.u0 + q.h * r.x[a], v = q.v0 + q.h * r.x[b];
      sum += r.w[a] * r.w[b] * Jacobian(ps, u, v) * PointFactor(ps, po, clip, Bilinear(ps, u, v));
    }
  }
  return q.h * q.h * sum;
}

// The pieces of the source for a near pair, depth first: a piece is split
// into quarters while it is below min_depth or larger than kNearSplit times
// its centre's distance to o's edges, to kNearMaxDepth levels.
void CouplingJob::NearPieces(const PatchGeom& ps, const PatchGeom& po, int min_depth,
                             std::vector<Piece>* out) const {
  out->clear();
  const auto split = [&](const Piece& q) {
    if (q.depth >= kNearMaxDepth) return false;
    if (q.depth < min_depth) return true;
    const Vec3 a = Bilinear(ps, q.u0, q.v0), b = Bilinear(ps, q.u0 + q.h, q.v0 + q.h);
    const Vec3 c = Bilinear(ps, q.u0 + q.h, q.v0), d = Bilinear(ps, q.u0, q.v0 + q.h);
    const double diameter = std::max(Length(b - a), Length(d - c));
    const Vec3 centre = Bilinear(ps, q.u0 + 0.5 * q.h, q.v0 + 0.5 * q.h);
    return diameter > kNearSplit * DistanceToEdges(centre, po);
  };
  Piece stack[4 * kNearMaxDepth + 1];
  int top = 0;
  stack[top++] = {0, 0, 1, 0};
  while (top > 0) {
    const Piece q = stack[--top];
    if (!split(q)) {
      out->push_back(q);
      continue;
    }
    const double h = 0.5 * q.h;
    for (int k = 0; k < 4; ++k)
      stack[top++] = {q.u0 + h * (k & 1), q.v0 + h * (k >> 1), h, q.depth + 1};
  }
}

// A_s F(s -> o), unoccluded.
//
// Near pairs (surfaces a few millimetres to centimetres apart, or meeting
// along an edge) are integrated adaptively: the point factor F(x -> o)
// changes over the source on the scale of x's distance to o's edges, which
// there is far below the patch size, and a fixed rule under-integrates it (a
// panel 1 cm under its ceiling kept 0.87 of its light in a closed room).
// The source is split as NearPieces says and each piece gets the near rule.
// A pair that needs no split keeps the one near rule over the whole source,
// as before.
double CouplingJob::Unoccluded(int s, int o, std::vector<Piece>* pieces) const {
  const PatchGeom& ps = g_[static_cast<std::size_t>(s)];
  const PatchGeom& po = g_[static_cast<std::size_t>(o)];
  const bool clip = Clips(ps, po);  // o reaches below s's tangent plane: clip per point
  const double dist = Length(po.centroid - ps.centroid);
  const double size = std::max(ps.diameter, po.diameter);
  if (dist >= o_.far_ratio * size && !clip) {
    return ps.area * PointFactor(ps, po, clip, ps.centroid);
  }
  if (dist >= o_.near_ratio * size) return PieceIntegral(ps, po, clip, mid_, {0, 0, 1, 0});
  NearPieces(ps, po, 0, pieces);
  double sum = 0;
  for (const Piece& q : *pieces) sum += PieceIntegral(ps, po, clip, near_, q);
  return sum;
}

// A near pair that the first rays found partly blocked: the integral of
// F(x -> o) V(x -> o) over the source, each piece of it (NearPieces, at
// least 4 x 4 of them) weighted by its own visibility: of the rays from its
// centre to o's visibility samples, the fraction unblocked among those the
// kernel weighs (a sample of o behind s's plane, or a piece behind o's
// plane, carries no light whether blocked or not: the clipped integral
// already left it out). Where visibility changes across the source (the
// sides of a panel 1 cm under its ceiling, the foot of a block) the product
// of the unoccluded factor and one visibility fraction is not the integral
// of their product.
double CouplingJob::NearWithVisibility(int s, int o, RowBuffers& b) {
  const PatchGeom& ps = g_[static_cast<std::size_t>(s)];
  const PatchGeom& po = g_[static_cast<std::size_t>(o)];
  const bool clip = Clips(ps, po);
  NearPieces(ps, po, 2, &b.pieces);
  const std::size_t per = static_cast<std::size_t>(rays_per_pair_);
  const std::array<float, 3>* so = &samples_[static_cast<std::size_t>(o) * per];
  b.rays3.clear();
  for (const Piece& q : b.pieces) {
    const Vec3 c = Bilinear(ps, q.u0 + 0.5 * q.h, q.v0 + 0.5 * q.h) + offset_ * ps.n;
    const std::array<float, 3> x = {static_cast<float>(c.x), static_cast<float>(c.y),
                                    static_cast<float>(c.z)};
    for (std::size_t k = 0; k < per; ++k) b.rays3.push_back(SegmentRay(x, so[k]));
  }
  Trace(b.rays3);
  double sum = 0;
  for (std::size_t p = 0; p < b.pieces.size(); ++p) {
    int visible = 0, valid = 0;
    for (std::size_t k = p * per; k < (p + 1) * per; ++k) {
      const RTCRay& r = b.rays3[k];
      const Vec3 dir{r.dir_x, r.dir_y, r.dir_z};
      if (Dot(dir, ps.n) <= 0 || Dot(dir, po.n) >= 0) continue;
      ++valid;
      visible += r.tfar >= 0 ? 1 : 0;
    }
    if (visible > 0) {
      sum += PieceIntegral(ps, po, clip, near_, b.pieces[p]) * visible / double(valid);
    }
  }
  return sum;
}

void CouplingJob::Trace(std::vector<RTCRay>& rays) {
  if (rays.empty()) return;
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  if (o_.ray_api == RayApi::kStream) {
    // Rays of one row start on one patch: coherent.
    ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    rtcOccluded1M(rtc_, &ctx, rays.data(), static_cast<unsigned>(rays.size()), sizeof(RTCRay));
  } else {
    for (RTCRay& r : rays) rtcOccluded1(rtc_, &ctx, &r);
  }
  rays_traced.fetch_add(static_cast<int64_t>(rays.size()), std::memory_order_relaxed);
}

// Appends the first rays_per_pair_ rays of pair (i, j): sample k of i to
// sample (k + shift) of j, the shift a hash of the pair, so neighbouring
// pairs do not reuse one alignment of the strata.
void CouplingJob::AddRays(int i, int j, std::vector<RTCRay>& rays) const {
  const std::size_t per = static_cast<std::size_t>(rays_per_pair_);
  const std::size_t shift = static_cast<std::size_t>((uint64_t(i) * 31 + uint64_t(j) * 17) % per);
  const std::array<float, 3>* si = &samples_[static_cast<std::size_t>(i) * per];
  const std::array<float, 3>* sj = &samples_[static_cast<std::size_t>(j) * per];
  // In place (one resize, not a push_back per ray: out-of-line push_back
  // calls showed as 8 % of the stage's profile on the Cornell box).
  const std::size_t base = rays.size();
  rays.resize(base + per);
  RTCRay* out = rays.data() + base;
  for (std::size_t k = 0; k < per; ++k) out[k] = SegmentRay(si[k], sj[(k + shift) % per]);
}

// Appends the second pass of a partly blocked pair (i, j): rays_per_pair_
// rays between points stratified on both patches afresh for this pair, and
// their kernel weights. A patch's own samples are the same for every pair,
// so an unlucky draw (a column of four samples in the fifth of a patch that
// a panel's edge covers) errs alike in every pair of its row, and the row
// sum with it; fresh points make each pair's error its own, and they average out
// along a row. The points are a hash of the two patches' centroids (the
// source's first), so the estimate is a function of the pair, not of patch
// order. Rays run from the source's points to the other's.
void CouplingJob::AddRefineRays(int i, int j, RowBuffers& b) const {
  const PatchGeom& pi = g_[static_cast<std::size_t>(i)];
  const PatchGeom& pj = g_[static_cast<std::size_t>(j)];
  const bool i_is_source = SourceFirst(pi, pj);
  const PatchGeom& ps = i_is_source ? pi : pj;
  const PatchGeom& po = i_is_source ? pj : pi;
  const uint64_t seed = HashPoint(HashPoint(0, ps.centroid), po.centroid);
  const int k = o_.visibility_grid, per = rays_per_pair_;
  const int shift = static_cast<int>(seed % uint64_t(per));
  const std::size_t base = b.rays2.size();
  b.rays2.resize(base + static_cast<std::size_t>(per));
  b.weights2.resize(b.rays2.size());
  RTCRay* rays = b.rays2.data() + base;
  double* weights = b.weights2.data() + base;
  for (int cell = 0; cell < per; ++cell) {
    // Nearly the whole cell (unbiased up to its 1% rims), still off the
    // patch's own edges.
    const Sample x = StratifiedSample(ps, k, cell, SplitMix(seed + 2 * uint64_t(cell)), 0.98);
    const int other = (cell + shift) % per;
    const Sample y = StratifiedSample(po, k, other, SplitMix(seed + 2 * uint64_t(other) + 1), 0.98);
    const Vec3 d = y.x - x.x;
    const double dd = Dot(d, d);
    // cos at x times cos at y over r^2 (per area on both patches): the
    // kernel of G at this pair of points; 0 where one point is behind the
    // other's plane (no light goes along that segment, blocked or not).
    weights[cell] = std::max(0.0, Dot(d, ps.n)) * std::max(0.0, -Dot(d, po.n)) / (dd * dd) *
                    x.density * y.density;
    rays[cell] = SegmentRay(ToFloat(x.x + offset_ * ps.n), ToFloat(y.x + offset_ * po.n));
  }
}

// The visibility of the q-th refined pair of b: the kernel-weighted
// fraction of its second-pass rays that are unblocked, i.e. the estimate of
// (integral of K V) / (integral of K) over the two patches, K the point to
// point kernel, which is what scales the unoccluded G to the occluded one.
// An unweighted fraction is the same where K is nearly constant, but where
// visibility correlates with K it is not: through the 1 cm gap between a
// panel and its ceiling a ceiling point reaches the walls only along
// grazing rays, which carry almost no light, and counting them as average
// rays made the covered ceiling patches' rows sum to 1.003 and more. If no
// ray carries weight (samples behind the planes), the plain fraction.
double CouplingJob::RefinedVisibility(std::size_t q, const RowBuffers& b) const {
  const std::size_t per = static_cast<std::size_t>(rays_per_pair_);
  double weight = 0, visible_weight = 0;
  int visible = 0;
  for (std::size_t r = q * per; r < (q + 1) * per; ++r) {
    const bool hit = b.rays2[r].tfar < 0;
    weight += b.weights2[r];
    if (!hit) {
      visible_weight += b.weights2[r];
      ++visible;
    }
  }
  return weight > 0 ? visible_weight / weight : visible / double(per);
}

int CouplingJob::Visible(const std::vector<RTCRay>& rays, std::size_t pair) const {
  const std::size_t per = static_cast<std::size_t>(rays_per_pair_);
  int visible = 0;
  for (std::size_t r = pair * per; r < (pair + 1) * per; ++r) visible += rays[r].tfar >= 0 ? 1 : 0;
  return visible;
}

void CouplingJob::Flush(int i, int j0, std::span<float> out, RowBuffers& b) {
  if (b.pair.empty()) return;
  Trace(b.rays);
  const double per = double(rays_per_pair_);
  // Pairs seen partly occluded get a second pass of rays (the ray count
  // adapts to the pair): their estimate has the largest variance, and they
  // are a small fraction of the traced pairs. The first pass only finds
  // them: its points are the patches' own, shared by every pair of the row
  // (AddRefineRays says why that matters). Near ones get visibility per
  // piece of the source instead (NearWithVisibility).
  b.refine.clear();
  b.rays2.clear();
  b.weights2.clear();
  int64_t near_refined = 0;
  for (std::size_t p = 0; p < b.pair.size(); ++p) {
    const int v = Visible(b.rays, p);
    const int j = b.pair[p];
    const bool partial = o_.refine_partial && v > 0 && v < rays_per_pair_ && rays_per_pair_ > 1;
    if (partial && Near(i, j)) {
      const bool i_is_source =
          SourceFirst(g_[static_cast<std::size_t>(i)], g_[static_cast<std::size_t>(j)]);
      out[static_cast<std::size_t>(j - j0)] = static_cast<float>(
          i_is_source ? NearWithVisibility(i, j, b) : NearWithVisibility(j, i, b));
      ++near_refined;
    } else if (partial) {
      b.refine.push_back(p);
      AddRefineRays(i, j, b);
    } else {
      out[static_cast<std::size_t>(b.pair[p] - j0)] = static_cast<float>(b.pending[p] * v / per);
    }
  }
  Trace(b.rays2);
  for (std::size_t q = 0; q < b.refine.size(); ++q) {
    const std::size_t p = b.refine[q];
    out[static_cast<std::size_t>(b.pair[p] - j0)] =
        static_cast<float>(b.pending[p] * RefinedVisibility(q, b));
  }
  refined.fetch_add(static_cast<int64_t>(b.refine.size()) + near_refined,
                    std::memory_order_relaxed);
  b.rays.clear();
  b.pair.clear();
  b.pending.clear();
}

void CouplingJob::RowSegment(int i, int j0, int j1, std::span<float> row, RowBuffers& b) {
  const PatchGeom& pi = g_[static_cast<std::size_t>(i)];
  int64_t facing_here = 0, traced_here = 0;
  for (int j = j0; j < j1; ++j) {
    const PatchGeom& pj = g_[static_cast<std::size_t>(j)];
    float& out = row[static_cast<std::size_t>(j - j0)];
    out = 0.0f;
    // Back-facing or coplanar: no exchange.
    double hi_j = -INFINITY, hi_i = -INFINITY;
    for (int a = 0; a < 4; ++a) hi_j = std::max(hi_j, Dot(pi.n, pj.c[static_cast<std::size_t>(a)]));
    if (hi_j - pi.d <= tol_) continue;
    for (int a = 0; a < 4; ++a) hi_i = std::max(hi_i, Dot(pj.n, pi.c[static_cast<std::size_t>(a)]));
    if (hi_i - pj.d <= tol_) continue;
    ++facing_here;
    const bool i_is_source = SourceFirst(pi, pj);
    const double g = i_is_source ? Unoccluded(i, j, &b.pieces) : Unoccluded(j, i, &b.pieces);
    if (!(g > 0)) continue;
    if (!MayOcclude(i, j)) {
      out = static_cast<float>(g);
      continue;
    }
    ++traced_here;
    AddRays(i, j, b.rays);
    b.pair.push_back(j);
    b.pending.push_back(g);
    if (b.rays.size() >= kFlushRays) Flush(i, j0, row, b);
  }
  Flush(i, j0, row, b);
  facing.fetch_add(facing_here, std::memory_order_relaxed);
  traced.fetch_add(traced_here, std::memory_order_relaxed);
}

}  // namespace

double PointToPolygonFactor(Vec3 x, Vec3 n_x, const Vec3* p, int m) {
  // F = 1/(2 pi) sum_k gamma_k (n_x . unit(a_k x a_k+1)), gamma_k the angle
  // the edge subtends at x. The sign depends on the polygon's winding
  // relative to x; a polygon facing x in x's upper hemisphere gives one sign
  // for every edge sum, so the magnitude is the factor.
  double sum = 0;
  for (int k = 0; k < m; ++k) {
    const Vec3 a = p[k] - x, b = p[(k + 1) % m] - x;
    const Vec3 c = Cross(a, b);
    const double cl = Length(c);
    if (!(cl > 0)) continue;  // x on the edge's line: the edge contributes 0
    sum += std::atan2(cl, Dot(a, b)) * Dot(n_x, c) / cl;
  }
  return std::abs(sum) / (2 * kPi);
}

double ClippedPointToPolygonFactor(Vec3 x, Vec3 n_x, const Vec3* p, int m) {
  Vec3 clipped[5];
  const int k = ClipToHemisphere(x, n_x, p, std::min(m, 4), clipped);
  return k >= 3 ? PointToPolygonFactor(x, n_x, clipped, k) : 0.0;
}

std::string FormFactorOptions::ToString() const {
  char buf[192];
  std::snprintf(buf, sizeof(buf),
                "visibility_grid=%d refine_partial=%d near_points=%d near_ratio=%g far_ratio=%g "
                "ray_api=%s num_threads=%d",
                visibility_grid, refine_partial ? 1 : 0, near_points, near_ratio, far_ratio,
                ray_api == RayApi::kStream ? "stream" : "single", num_threads);
  return buf;
}

std::string FormFactorStats::ToString() const {
  char buf[192];
  std::snprintf(buf, sizeof(buf),
                "%lld pairs, %lld facing, %lld traced, %lld refined, %lld rays in %.3f s",
                static_cast<long long>(pairs), static_cast<long long>(pairs_facing),
                static_cast<long long>(pairs_traced), static_cast<long long>(pairs_refined),
                static_cast<long long>(rays), seconds);
  return buf;
}

namespace {

// A stride near n / golden ratio that is coprime to n (1 for n <= 2), so
// that t -> t * stride mod n visits every row once, well spread.
int RowStride(int n) {
  int s = std::max(1, static_cast<int>(0.618 * n));
  while (std::gcd(s, n) != 1) ++s;
  return s;
}

}  // namespace

StatusOr<SymmetricCoupling> ComputeCoupling(const Scene& scene, const Mesh& mesh,
                                            const FormFactorOptions& options, const JobHooks& hooks,
                                            FormFactorStats* stats) {
  const auto t0 = std::chrono::steady_clock::now();
  RELIGHT_RETURN_IF_ERROR(CheckOptions(options));
  const int n = mesh.num_patches();
  RELIGHT_ASSIGN_OR_RETURN(EmbreeDevice device, EmbreeDevice::Create());
  RELIGHT_ASSIGN_OR_RETURN(EmbreeScene rtc, EmbreeScene::Build(device, scene));

  SymmetricCoupling g;
  CouplingJob job(scene, mesh, options, rtc.get());
  try {
    g = SymmetricCoupling(n);
    job.Prepare();
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("form factors: cannot allocate G and its work arrays for " +
                                  std::to_string(n) + " patches");
  }

  const int64_t total_pairs = int64_t(n) * (n - 1) / 2;
  std::atomic<int64_t> pairs_done{0};
  const std::thread::id caller = std::this_thread::get_id();
  // Rows in a scrambled order, row (t * stride) mod n at step t with the
  // stride coprime to n, so that every stretch of the run mixes rows of all
  // surfaces and the fraction of pairs done grows at a steady pace: in mesh
  // order the cost of a pair varies several-fold from surface to surface
  // (the Cornell box's first fifth of pairs took a tenth of the time), and
  // the ETA built on that fraction was off as much. Rows are independent, so
  // G is the same in any order; the last chunks are short next to the run.
  const int stride = RowStride(n);
  constexpr int kGrain = 4;
  ParallelFor(
      0, n, kGrain,
      [&](int begin, int end) {
        if (hooks.cancelled()) return;
        // Per chunk, not thread_local: a service thread must not keep the
        // buffers after the job.
        RowBuffers buffers;
        buffers.rays.reserve(kFlushRays + 256);
        int64_t done = 0;
        for (int t = begin; t < end; ++t) {
          const int i = static_cast<int>(int64_t(t) * stride % n);
          const std::span<float> row = g.row(i);
          row[static_cast<std::size_t>(i)] = 0.0f;  // planar patches do not see themselves
          job.RowSegment(i, 0, i, row.first(static_cast<std::size_t>(i)), buffers);
          done += i;
        }
        const int64_t all = pairs_done.fetch_add(done, std::memory_order_relaxed) + done;
        if (std::this_thread::get_id() == caller && total_pairs > 0) {
          hooks.Report(double(all) / double(total_pairs));
        }
      },
      options.num_threads);
  if (hooks.cancelled()) return CancelledError("form factors cancelled");
  RELIGHT_RETURN_IF_ERROR(device.TakeError());
  hooks.Report(1.0);
  if (stats != nullptr) {
    stats->pairs = total_pairs;
    stats->pairs_facing = job.facing.load();
    stats->pairs_traced = job.traced.load();
    stats->pairs_refined = job.refined.load();
    stats->rays = job.rays_traced.load();
    stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return g;
}

}  // namespace relight::engine

namespace relight::engine {

struct CouplingBlocks::Impl {
  Impl(const Scene& s, const Mesh& m, const FormFactorOptions& o, EmbreeDevice d, EmbreeScene r)
      : scene(s),
        mesh(m),
        options(o),
        device(std::move(d)),
        rtc(std::move(r)),
        job(scene, mesh, options, rtc.get()) {}

  const Scene& scene;
  const Mesh& mesh;
  const FormFactorOptions options;  // the job refers to this copy
  EmbreeDevice device;
  EmbreeScene rtc;
  CouplingJob job;
  int64_t pairs = 0;
  double seconds = 0;
};

CouplingBlocks::CouplingBlocks(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
CouplingBlocks::CouplingBlocks(CouplingBlocks&&) noexcept = default;
CouplingBlocks& CouplingBlocks::operator=(CouplingBlocks&&) noexcept = default;
CouplingBlocks::~CouplingBlocks() = default;

StatusOr<CouplingBlocks> CouplingBlocks::Create(const Scene& scene, const Mesh& mesh,
                                                const FormFactorOptions& options) {
  RELIGHT_RETURN_IF_ERROR(CheckOptions(options));
  RELIGHT_ASSIGN_OR_RETURN(EmbreeDevice device, EmbreeDevice::Create());
  RELIGHT_ASSIGN_OR_RETURN(EmbreeScene rtc, EmbreeScene::Build(device, scene));
  try {
    auto impl = std::make_unique<Impl>(scene, mesh, options, std::move(device), std::move(rtc));
    impl->job.Prepare();
    return CouplingBlocks(std::move(impl));
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("form factors: cannot allocate the work arrays for " +
                                  std::to_string(mesh.num_patches()) + " patches");
  }
}

int CouplingBlocks::num_patches() const { return impl_->mesh.num_patches(); }

Status CouplingBlocks::ComputeLower(int row_begin, int row_end, int col_begin, int col_end,
                                    float* out, int64_t ld) {
  const int n = num_patches();
  CHECK(0 <= row_begin && row_begin <= row_end && row_end <= n);
  CHECK(0 <= col_begin && col_begin <= col_end && col_end <= n);
  CHECK_GE(ld, int64_t{row_end - row_begin});
  const auto t0 = std::chrono::steady_clock::now();
  std::atomic<int64_t> pairs{0};
  try {
    ParallelFor(
        row_begin, row_end, 4,
        [&](int begin, int end) {
          RowBuffers buffers;
          buffers.rays.reserve(kFlushRays + 256);
          std::vector<float> segment;
          int64_t done = 0;
          for (int i = begin; i < end; ++i) {
            // Row i's columns [col_begin, min(col_end, i)) are its pairs
            // (i, j < i); column i, if in range, is the diagonal.
            const int j1 = std::min(col_end, i);
            float* column_i = out + (i - row_begin);
            if (j1 > col_begin) {
              segment.resize(static_cast<std::size_t>(j1 - col_begin));
              impl_->job.RowSegment(i, col_begin, j1, segment, buffers);
              for (int j = col_begin; j < j1; ++j) {
                column_i[(j - col_begin) * ld] = segment[static_cast<std::size_t>(j - col_begin)];
              }
              done += j1 - col_begin;
            }
            if (i >= col_begin && i < col_end) column_i[(i - col_begin) * ld] = 0.0f;
          }
          pairs.fetch_add(done, std::memory_order_relaxed);
        },
        impl_->options.num_threads);
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("form factors: out of memory for a block of rows " +
                                  std::to_string(row_begin) + ".." + std::to_string(row_end));
  }
  impl_->pairs += pairs.load();
  impl_->seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return impl_->device.TakeError();
}

FormFactorStats CouplingBlocks::stats() const {
  FormFactorStats s;
  s.pairs = impl_->pairs;
  s.pairs_facing = impl_->job.facing.load();
  s.pairs_traced = impl_->job.traced.load();
  s.pairs_refined = impl_->job.refined.load();
  s.rays = impl_->job.rays_traced.load();
  s.seconds = impl_->seconds;
  return s;
}

}  // namespace relight::engine
