// Emission for `relight solve` and `relight render`: emitter-group scales
// from --group flags, dense per-patch emission from a CSV file, or the
// scene's own emission when neither is given.
#pragma once

#include <string>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"

namespace relight::cli {

// "R,G,B" (three non-negative finite numbers) or a single "S" meaning S,S,S.
// INVALID_ARGUMENT naming `what` and the text otherwise.
StatusOr<v1::Rgb> ParseRgb(const std::string& text, const std::string& what);

// Fills request->emission from the flags:
//   groups (each "NAME=SCALE" or "NAME=R,G,B") -> GroupEmission;
//   emission_csv (path) -> DenseEmission for num_patches patches;
//   neither -> SceneEmission (the scene's own emission).
// Both at once is INVALID_ARGUMENT. The CSV has lines "patch,r,g,b"
// (0-based patch index, W/m^2); '#' comments, blank lines and one header
// line are allowed, patches not listed emit 0. Its errors name the file and
// line (an unreadable file is NOT_FOUND).
Status SetEmission(const std::vector<std::string>& groups, const std::string& emission_csv,
                   int num_patches, v1::RelightRequest* request);

}  // namespace relight::cli
