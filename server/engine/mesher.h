// Meshing: subdivides a validated Scene's faces into the patches that the
// form factors and the radiosity system work on.
//
// Each quad face becomes an a x b grid of planar quads (bilinear in the
// face's corners), each triangle a k x k grid of similar triangles, so every
// patch lies exactly in its face's plane and keeps its orientation. a, b and
// k are the smallest counts whose edges are at most the target edge length.
//
// Contact grading (MeshOptions::grade_contacts, on by default): where a face
// touches or nearly touches another (contact_lines.h: a block's foot on a
// floor, a table against a wall), patches are graded toward the contact
// line, so the patch next to it is a quarter of the normal edge: a quad
// whose own edge touches gets rows (or columns) of 1/4, 1/4 and 1/2 of the
// normal size along that edge (tensor grading); cells of a face that a
// contact line crosses, and of a triangle near any contact line, are halved
// twice near the line (quadtree). Faces without contacts are meshed exactly
// as without grading. Refined cells leave T-junctions: a halved cell's
// midpoints are corners of its quarters but not of the neighbour that was
// not halved (planar, same face, same orientation; the vertex map then has
// vertices that lie on another patch's edge).
//
// Patches are emitted face by face, row by row (a halved cell's quarters in
// its place, depth first): the same scene and options always give the same
// patches in the same order (bit for bit).
//
// The vertex map: every patch corner is also a vertex of Mesh::vertices_m,
// shared between the patches of one surface that meet there (corners of
// different surfaces are never merged, so a colour edge stays sharp). A
// client draws smooth per-vertex results with PatchToVertexValues.
//
// Thread-safety: functions are pure; a Mesh is a value, const access from
// many threads is safe.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "server/common/status.h"
#include "server/common/vec3.h"
#include "server/engine/scene.h"

namespace relight::engine {

struct MeshOptions {
  // Exactly one of the two must be > 0.
  // Longest patch edge, metres.
  double max_edge_m = 0;
  // Aim: the largest patch count <= target_patches reachable with one common
  // edge length for all faces (found by bisection on that length; graded
  // patches count).
  int64_t target_patches = 0;
  // Grade patches toward contact lines (above). Off: the uniform grid only.
  // If even one patch per face plus the grading exceeds target_patches, the
  // mesh is not graded.
  bool grade_contacts = true;
};

struct Patch {
  int32_t surface = 0;  // index into Scene::surfaces
  int32_t face = 0;     // index into Scene::faces
  double area_m2 = 0;
  Vec3 centroid_m;
  Vec3 normal;  // unit, towards the front
  // Counter-clockwise seen from the front; corners_m[3] repeats corners_m[2]
  // for triangles so a patch is always a (possibly collapsed) bilinear quad.
  std::array<Vec3, 4> corners_m;
  int32_t num_corners = 4;          // 3 or 4
  std::array<int32_t, 4> vertex{};  // corners' indices in Mesh::vertices_m
};

// A T-junction of the vertex map: `vertex` lies at the midpoint of the edge
// a-b of a patch of the same surface whose corner it is not (contact
// grading's halved cells next to unhalved ones).
struct HangingVertex {
  int32_t vertex = 0, a = 0, b = 0;
};

struct Mesh {
  std::vector<Patch> patches;
  std::vector<Vec3> vertices_m;         // the vertex map's vertices
  std::vector<int32_t> vertex_surface;  // surface of each vertex
  // Derived from the above by FindHangingVertices (MeshScene and the record
  // codec's reader call it); not stored.
  std::vector<HangingVertex> hanging;

  int num_patches() const { return static_cast<int>(patches.size()); }
  std::string ToString() const;  // counts, for logs
};

// REQUIRES: ValidateScene(scene, limits) is OK.
// On success returns the mesh. INVALID_ARGUMENT when the options are not
// exactly one positive value, when target_patches is below the face count
// (every face is at least one patch), or when the result would exceed
// limits.max_patches (naming both counts); nothing is returned then.
StatusOr<Mesh> MeshScene(const Scene& scene, const MeshOptions& options,
                         const SceneLimits& limits = {});

// Fills mesh->hanging from the patches and the vertex map: every vertex at
// the midpoint of a patch edge (and of the halves of that edge, for
// two-level refinement) that is not that patch's corner.
void FindHangingVertices(Mesh* mesh);

// Area-weighted average of per-patch values at each vertex of the vertex
// map, except that a hanging vertex takes the mean of its edge's two ends
// (so smooth shading is continuous across a T-junction: the coarse patch
// interpolates along that edge, and now so do the fine ones): per_patch
// holds num_patches * components values (patch-major); the result holds
// vertices_m.size() * components. REQUIRES: per_patch.size() ==
// mesh.num_patches() * components.
std::vector<float> PatchToVertexValues(const Mesh& mesh, std::span<const float> per_patch,
                                       int components);

}  // namespace relight::engine
