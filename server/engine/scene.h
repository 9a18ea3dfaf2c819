// Scene: a diffuse scene as a client uploads it, before meshing.
//
// Vertices are positions in metres. Faces are triangles or planar convex
// quads; each belongs to one Surface, which carries the material:
// reflectance (RGB, each channel in [0, 1)), emission (RGB luminous exitance,
// lm/m^2, >= 0) and an optional emitter group (a luminaire circuit such as
// "downlights-east"; several surfaces may share one group). A face's front is
// the side from which its vertices run counter-clockwise; only the front
// exchanges light (the back of a face is black and emits nothing).
//
// A Scene is a plain value type: no invariants are enforced until
// ValidateScene accepts it, and every engine function that takes a Scene
// REQUIRES a validated one. Not thread-safe for mutation; const access from
// many threads is safe.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "server/common/status.h"
#include "server/common/vec3.h"
#include "server/engine/radiosity_system.h"

namespace relight::engine {

struct Surface {
  std::string name;           // unique within the scene, non-empty
  Rgb reflectance{};          // each channel in [0, 1)
  Rgb emission_w_m2{};        // exitance, lm/m^2 by convention (the name is older), >= 0
  std::string emitter_group;  // empty: not part of a luminaire circuit
};

struct Face {
  // vertex[0..num_vertices) index Scene::vertices_m; vertex[3] is unused for
  // triangles.
  std::array<int32_t, 4> vertex{};
  int32_t num_vertices = 3;  // 3 or 4
  int32_t surface = 0;       // index into Scene::surfaces
};

struct Scene {
  std::vector<Vec3> vertices_m;
  std::vector<Surface> surfaces;
  std::vector<Face> faces;
};

// Limits a server applies to uploads. Counts above a limit are rejected by
// validation (vertices, faces, surfaces) or by the mesher (patches).
struct SceneLimits {
  int64_t max_vertices = 1'000'000;
  int64_t max_faces = 1'000'000;
  int64_t max_surfaces = 65'536;
  int64_t max_patches = 20'000;
  // Why max_patches is what it is (a server derives it from its memory),
  // appended to the mesher's error in parentheses; empty: nothing appended.
  std::string max_patches_reason{};
  // A face whose area is below min_face_area_rel * (scene bounding-box
  // diagonal)^2 is degenerate (zero or near-zero area).
  double min_face_area_rel = 1e-12;
  // A quad is non-planar when a vertex lies further than this fraction of
  // its longer diagonal from the quad's mean plane (1e-4: 0.1 mm on a 1 m
  // quad; the Cornell box's published red wall, 3.2 mm over 0.78 m, fails).
  double max_quad_nonplanarity_rel = 1e-4;
};

// Checks every rule and reports every violation, not just the first: one
// line per problem naming the element (vertex, face or surface index) and the
// surface name, and the offending value. A scene is accepted whole or not at
// all.
// Returns OK when the scene is valid. Otherwise INVALID_ARGUMENT whose
// message lists the problems ("; "-separated, the first 64 and a count of the
// rest), covering: counts above `limits`; non-finite vertex coordinates;
// faces with a vertex count other than 3 or 4, a vertex or surface index out
// of range, a repeated vertex, zero or near-zero area, a non-planar or
// non-convex quad; surfaces with an empty or duplicate name, reflectance
// outside [0, 1) or non-finite in any channel, negative or non-finite
// emission.
Status ValidateScene(const Scene& scene, const SceneLimits& limits = {});

}  // namespace relight::engine
