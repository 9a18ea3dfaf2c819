#include "server/engine/contact_lines.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>

namespace relight::engine {
namespace {

struct FaceGeometry {
  std::array<Vec3, 4> v;
  int m = 0;
  Vec3 n;             // unit, towards the front
  double offset = 0;  // Dot(n, x) of the face's plane
  Vec3 centroid;
  Vec3 lo, hi;
};

FaceGeometry Geometry(const Scene& scene, const Face& f) {
  FaceGeometry g;
  g.m = f.num_vertices;
  g.lo = {INFINITY, INFINITY, INFINITY};
  g.hi = {-INFINITY, -INFINITY, -INFINITY};
  for (int k = 0; k < g.m; ++k) {
    const Vec3 p =
        scene.vertices_m[static_cast<std::size_t>(f.vertex[static_cast<std::size_t>(k)])];
    g.v[static_cast<std::size_t>(k)] = p;
    g.centroid += (1.0 / g.m) * p;
    g.lo = {std::min(g.lo.x, p.x), std::min(g.lo.y, p.y), std::min(g.lo.z, p.z)};
    g.hi = {std::max(g.hi.x, p.x), std::max(g.hi.y, p.y), std::max(g.hi.z, p.z)};
  }
  g.n = Normalize(NewellNormal(g.v, g.m));
  g.offset = Dot(g.n, g.centroid);
  return g;
}

// Distance from p to the infinite line through a and b.
double LineDistance(Vec3 p, Vec3 a, Vec3 b) {
  const Vec3 d = b - a;
  const double len = Length(d);
  return len > 0 ? Length(Cross(p - a, d)) / len : Length(p - a);
}

// The lines one ordered pair gives: edges of `a` lying on `b`.
void PairLines(const FaceGeometry& a, int32_t fa, const FaceGeometry& b, int32_t fb, double gap,
               double eps, std::vector<ContactLine>& out) {
  // Only faces on b's front side touch b where it exchanges light.
  if (Dot(b.n, a.centroid) - b.offset < -gap) return;
  double b_front = -INFINITY;  // how far b reaches in front of a
  for (int k = 0; k < b.m; ++k) {
    b_front = std::max(b_front, Dot(a.n, b.v[static_cast<std::size_t>(k)]) - a.offset);
  }
  for (int k = 0; k < a.m; ++k) {
    const Vec3 p = a.v[static_cast<std::size_t>(k)];
    const Vec3 q = a.v[static_cast<std::size_t>((k + 1) % a.m)];
    const double dp = Dot(b.n, p) - b.offset, dq = Dot(b.n, q) - b.offset;
    if (std::abs(dp) > gap || std::abs(dq) > gap) continue;
    const Vec3 pp = p - dp * b.n, qq = q - dq * b.n;  // on b's plane
    // Clip pp -> qq to b's convex polygon.
    double t0 = 0, t1 = 1;
    for (int j = 0; j < b.m && t0 < t1; ++j) {
      const Vec3 bj = b.v[static_cast<std::size_t>(j)];
      const Vec3 inward = Normalize(Cross(b.n, b.v[static_cast<std::size_t>((j + 1) % b.m)] - bj));
      const double fp = Dot(inward, pp - bj) + eps, fq = Dot(inward, qq - bj) + eps;
      if (fp < 0 && fq < 0) t1 = -1;
      if (fp < 0 && fq >= 0) t0 = std::max(t0, fp / (fp - fq));
      if (fq < 0 && fp >= 0) t1 = std::min(t1, fp / (fp - fq));
    }
    if (!(t1 - t0 > 0) || (t1 - t0) * Length(qq - pp) <= 1e3 * eps) continue;
    const Vec3 s0 = pp + t0 * (qq - pp), s1 = pp + t1 * (qq - pp);
    // Along one of b's own edges: a corner of two faces, not a contact.
    bool on_boundary = false;
    const double boundary_tol = std::max(gap, 1e3 * eps);
    for (int j = 0; j < b.m && !on_boundary; ++j) {
      const Vec3 bj = b.v[static_cast<std::size_t>(j)];
      const Vec3 bk = b.v[static_cast<std::size_t>((j + 1) % b.m)];
      on_boundary =
          LineDistance(s0, bj, bk) <= boundary_tol && LineDistance(s1, bj, bk) <= boundary_tol;
    }
    if (on_boundary) continue;
    ContactLine on_b;
    on_b.face = fb;
    on_b.a_m = s0;
    on_b.b_m = s1;
    // A face standing on b (not parallel to it) covers the side behind it.
    if (std::abs(Dot(a.n, b.n)) < 0.99) {
      on_b.has_side = true;
      on_b.side_normal = a.n;
      on_b.side_offset = a.offset;
    }
    out.push_back(on_b);
    if (b_front > gap) {
      ContactLine on_a;
      on_a.face = fa;
      on_a.a_m = p + t0 * (q - p);
      on_a.b_m = p + t1 * (q - p);
      on_a.edge = k;
      out.push_back(on_a);
    }
  }
}

}  // namespace

std::vector<ContactLine> FindContactLines(const Scene& scene, double max_gap_m) {
  const std::size_t nf = scene.faces.size();
  std::vector<FaceGeometry> g(nf);
  Vec3 lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
  for (std::size_t f = 0; f < nf; ++f) {
    g[f] = Geometry(scene, scene.faces[f]);
    lo = {std::min(lo.x, g[f].lo.x), std::min(lo.y, g[f].lo.y), std::min(lo.z, g[f].lo.z)};
    hi = {std::max(hi.x, g[f].hi.x), std::max(hi.y, g[f].hi.y), std::max(hi.z, g[f].hi.z)};
  }
  // Rounding of positions and projections: far below any gap or patch.
  const double eps = 1e-9 * std::max(Length(hi - lo), 1e-30);
  const double gap = std::max(max_gap_m, eps);
  // Sweep along x: candidate pairs are those whose grown boxes overlap.
  std::vector<int32_t> order(nf);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int32_t x, int32_t y) {
    return g[static_cast<std::size_t>(x)].lo.x < g[static_cast<std::size_t>(y)].lo.x;
  });
  std::vector<ContactLine> lines;
  for (std::size_t i = 0; i < nf; ++i) {
    const int32_t fi = order[i];
    const FaceGeometry& a = g[static_cast<std::size_t>(fi)];
    for (std::size_t j = i + 1; j < nf; ++j) {
      const int32_t fj = order[j];
      const FaceGeometry& b = g[static_cast<std::size_t>(fj)];
      if (b.lo.x > a.hi.x + gap) break;
      if (b.lo.y > a.hi.y + gap || a.lo.y > b.hi.y + gap || b.lo.z > a.hi.z + gap ||
          a.lo.z > b.hi.z + gap) {
        continue;
      }
      PairLines(a, fi, b, fj, gap, eps, lines);
      PairLines(b, fj, a, fi, gap, eps, lines);
    }
  }
  // By face; within a face in the sweep's (deterministic) order.
  std::stable_sort(lines.begin(), lines.end(),
                   [](const ContactLine& x, const ContactLine& y) { return x.face < y.face; });
  return lines;
}

}  // namespace relight::engine
