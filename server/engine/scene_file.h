// The relight scene text format (docs/scene.md): a small line-based format
// for built-in scenes such as the Cornell box and for hand-written test
// scenes.
//
//   relight-scene 1
//   surface NAME RHO_R RHO_G RHO_B E_R E_G E_B [EMITTER_GROUP]
//   v X Y Z                 (metres)
//   f SURFACE_NAME I J K [L]  (0-based vertex indices)
//
// '#' starts a comment; blank lines are ignored. Surfaces must be declared
// before the faces that name them. Parsing checks syntax only; the result
// still goes through ValidateScene. Functions are thread-safe (no shared
// state).
#pragma once

#include <string>
#include <string_view>

#include "server/common/status.h"
#include "server/engine/scene.h"

namespace relight::engine {

// Parses scene text. On success returns the (unvalidated) scene. On failure
// INVALID_ARGUMENT naming the first bad line ("line 12: ...") and nothing
// else is returned.
StatusOr<Scene> ParseSceneText(std::string_view text);

// Reads and parses a scene file. NOT_FOUND if it cannot be opened, otherwise
// as ParseSceneText, with the path prefixed to the message.
StatusOr<Scene> LoadSceneFile(const std::string& path);

// The directory of the scenes shipped with relight (server/engine/data in
// the source tree, fixed at build time via RELIGHT_DATA_DIR), and the path of
// the Cornell box in it.
std::string BuiltinDataDir();
std::string CornellBoxPath();

// LoadSceneFile(CornellBoxPath()), then ValidateScene.
StatusOr<Scene> LoadCornellBox();

}  // namespace relight::engine
