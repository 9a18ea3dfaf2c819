// Scene import for clients: Wavefront OBJ + MTL into a SceneData ready to
// upload (docs/scene.md, "Importing OBJ", is the user-facing description).
//
// Parsing is tinyobjloader's; a strict line scan of the same text runs first
// so that every import error names the file, the line and the element
// ("room.mtl:12: material \"red\": Kd 1.2 0.5 0.5 is outside [0, 1)")
// instead of being silently read as 0, as tinyobjloader does with text it
// does not understand.
//
// What the import maps:
//   - positions `v` (scaled by ObjImportOptions::unit to metres); normals,
//     texture coordinates, smoothing groups, lines and points are ignored;
//   - faces `f`: triangles pass through; a quad passes through as a quad
//     when it is planar and convex, else it is split into two triangles; a
//     polygon with 5+ vertices is fan-triangulated from its first vertex
//     (it must be convex, or at least fan-able from that vertex);
//   - materials: Kd -> reflectance, Ke -> emission (lm/m^2); a material named
//     NAME@GROUP is surface NAME in emitter group GROUP; a groups side file
//     assigns emitter groups by material name;
//   - surfaces: one per material (or per group and material, see
//     SurfaceNaming), in order of first use; unused materials are dropped.
// Geometry is not validated beyond what the mapping needs (degenerate faces,
// duplicate vertices, ...): the server's ValidateScene reports those.
//
// Thread safety: the functions are pure (they read files, keep no state) and
// may be called from many threads at once.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "client/client.h"
#include "server/common/status.h"

namespace relight::client {

enum class LengthUnit { kMetre, kCentimetre, kMillimetre };

// "m", "cm" or "mm" -> the unit; anything else is INVALID_ARGUMENT.
StatusOr<LengthUnit> ParseLengthUnit(std::string_view text);
// 1, 0.01 or 0.001.
double MetresPerUnit(LengthUnit unit);

// How faces are grouped into surfaces. In both modes faces with no material
// (before any `usemtl`) form one surface per group name (the last `o` or `g`
// name, "default" if none) with ObjImportOptions::default_reflectance.
enum class SurfaceNaming {
  // One surface per material, named after it (without any @GROUP suffix).
  // Groups that share a material share its surface.
  kMaterial,
  // One surface per (group, material) pair: named GROUP when the group uses
  // only one material in the whole file, GROUP/MATERIAL when it uses several,
  // MATERIAL for faces outside any group. Use it to address objects
  // separately (e.g. to fetch each wall's patches).
  kGroup,
};

struct ObjImportOptions {
  LengthUnit unit = LengthUnit::kMetre;
  SurfaceNaming naming = SurfaceNaming::kMaterial;
  // Emitter-group side file (lines "MATERIAL GROUP"). "" = use
  // <obj without extension>.groups next to the OBJ if it exists
  // (ImportObjFile only; see find_groups_file).
  std::string groups_path;
  bool find_groups_file = true;
  // Reflectance of faces that have no material.
  std::array<float, 3> default_reflectance = {0.5f, 0.5f, 0.5f};
};

struct ImportedScene {
  SceneData scene;
  std::string groups_file;            // the side file applied, "" if none
  int64_t quads_split = 0;            // non-planar or non-convex quads made two triangles
  int64_t polygons_triangulated = 0;  // faces with 5+ vertices fanned into triangles
  std::vector<std::string> warnings;  // tinyobjloader's MTL warnings, "FILE: ..." each
};

// Imports the OBJ at `obj_path`; `mtllib` files are resolved relative to its
// folder. Messages name files as the paths are given (obj_path, or its
// folder joined with the mtllib name).
// Returns the scene on success. Errors: NOT_FOUND when the OBJ, an MTL it
// names, or an explicitly given groups file cannot be read;
// INVALID_ARGUMENT (naming file, line and element) for a statement that
// does not parse or is not supported, a face index of 0 or out of range, a
// face with fewer than 3 vertices, `usemtl` of a material no MTL defines, a
// used material with Kd outside [0, 1) or negative/non-finite Ke, a
// non-fan-able polygon, two surfaces with one name, a bad groups file line,
// or a file with no faces.
StatusOr<ImportedScene> ImportObjFile(const std::string& obj_path,
                                      const ObjImportOptions& options = {});

// The same from memory (tests, tools that already hold the text). `mtl` maps
// the names `mtllib` uses to MTL texts; a name not in it is NOT_FOUND.
// `groups`, if set, is the side file's text (options.groups_path and
// find_groups_file are ignored). The names are used in messages only.
struct ObjTexts {
  std::string obj_name = "scene.obj";
  std::string obj;
  std::map<std::string, std::string> mtl;
  std::string groups_name = "scene.groups";
  std::optional<std::string> groups;
};
StatusOr<ImportedScene> ImportObjText(const ObjTexts& texts, const ObjImportOptions& options = {});

}  // namespace relight::client
