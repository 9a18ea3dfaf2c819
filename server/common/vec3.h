// Vec3: the project's one 3-vector, double precision: scene positions in
// metres, unit normals, camera frames. The engine (scene, mesher, form
// factors), the thin client (OBJ import, rendering) and the tests all use it;
// it lives in relight_common so the client can include it without linking the
// engine. Why not Eigen's Vector3d: docs/architecture.md, "Vector maths".
//
// A plain value type; all functions are pure and thread-safe.
#pragma once

#include <cmath>
#include <string>

namespace relight {

struct Vec3 {
  double x = 0, y = 0, z = 0;

  friend Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
  friend Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
  friend Vec3 operator*(double s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
  friend Vec3 operator*(Vec3 a, double s) { return {s * a.x, s * a.y, s * a.z}; }
  Vec3& operator+=(Vec3 b) {
    x += b.x;
    y += b.y;
    z += b.z;
    return *this;
  }
  friend bool operator==(const Vec3&, const Vec3&) = default;

  std::string ToString() const;  // "(x, y, z)"
};

inline double Dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline Vec3 Cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double Length(Vec3 a) { return std::sqrt(Dot(a, a)); }
// a / |a|; the zero vector stays zero.
inline Vec3 Normalize(Vec3 a) {
  const double l = Length(a);
  return l > 0 ? (1.0 / l) * a : Vec3{};
}
inline bool IsFinite(Vec3 a) {
  return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z);
}

// Newell's normal of a polygon (twice its vector area; exact for planar
// polygons, a robust average for slightly non-planar ones). The front side is
// the one from which the vertices run counter-clockwise.
template <typename Points>
Vec3 NewellNormal(const Points& p, int count) {
  Vec3 n;
  for (int k = 0; k < count; ++k) n += Cross(p[k], p[(k + 1) % count]);
  return n;
}

}  // namespace relight
