// Where the scenes the CLI uploads come from: OBJ + MTL files (through
// client/scene_import.h), relight's own scene text format (.scene, parsed by
// the engine), and the scenes built into the binary ("builtin:cornell_box").
#pragma once

#include <string>
#include <vector>

#include "client/client.h"
#include "client/scene_import.h"
#include "server/common/status.h"
#include "server/common/vec3.h"
#include "server/engine/scene.h"

namespace relight::cli {

// The name of the built-in Cornell box as an upload FILE.
inline constexpr const char* kBuiltinCornellBox = "builtin:cornell_box";

struct LoadedScene {
  client::SceneData scene;
  std::string default_name;        // the file's stem, for --name's default
  std::vector<std::string> notes;  // what the import did, for standard error
  // The up axis by the input's format, for a layout's straight-down aim:
  // +y for the built-in Cornell box (its published data are y up) and for
  // OBJ (y up by convention; the importer converts no axes); +z for .scene
  // files, whose format cannot state an axis (docs/scene.md), as the server.
  Vec3 up{0, 0, 1};
};

// Reads `path` by its extension (.obj, .scene) or built-in name. OBJ units
// and groups come from `obj`; a .scene file is in metres already.
// Errors: NOT_FOUND for a missing file, INVALID_ARGUMENT (file, line,
// element) for a bad one, INVALID_ARGUMENT for an unknown extension.
StatusOr<LoadedScene> LoadScene(const std::string& path, const client::ObjImportOptions& obj);

// An --up value: x, y, z, -x, -y or -z (also +x, +y, +z) into a unit
// vector. INVALID_ARGUMENT naming the value otherwise.
StatusOr<Vec3> ParseUpAxis(const std::string& text);

// An engine scene in wire form (faces as 5 values, triangles with v3 = ~0).
client::SceneData ToSceneData(const engine::Scene& scene);

// The Cornell box built into this binary (server/engine/data at build time).
StatusOr<client::SceneData> BuiltinCornellBox();

}  // namespace relight::cli
