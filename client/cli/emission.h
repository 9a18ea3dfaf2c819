// Emission for `relight solve` and `relight render`: emitter-group and
// luminaire-circuit levels from --group and --circuit flags (one namespace
// on the server: a level for a name dims both), dense per-patch emission
// from a CSV file, or the scene's own emission (every emitting surface and
// every luminaire at nominal) when none is given.
#pragma once

#include <string>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"

namespace relight::cli {

// "R,G,B" (three non-negative finite numbers) or a single "S" meaning S,S,S.
// INVALID_ARGUMENT naming `what` and the text otherwise.
StatusOr<v1::Rgb> ParseRgb(const std::string& text, const std::string& what);

// What to emit, as the flags give it.
struct EmissionChoice {
  std::vector<std::string> groups;    // --group NAME=SCALE | NAME=R,G,B
  std::vector<std::string> circuits;  // --circuit NAME=LEVEL | NAME=R,G,B
  std::string csv;                    // --emission FILE.csv
};

// Fills request->emission from the flags:
//   groups and circuits -> GroupEmission.scales (a name given twice, by
//     either flag, is INVALID_ARGUMENT: they share one namespace);
//   csv (path) -> DenseEmission for num_patches patches;
//   none -> SceneEmission (the scene's own emission and all luminaires).
// Levels with a CSV is INVALID_ARGUMENT. The CSV has lines "patch,r,g,b"
// (0-based patch index, lm/m^2); '#' comments, blank lines and one header
// line are allowed, patches not listed emit 0. Its errors name the file and
// line (an unreadable file is NOT_FOUND).
Status SetEmission(const EmissionChoice& choice, int num_patches, v1::RelightRequest* request);
// The same without circuits.
Status SetEmission(const std::vector<std::string>& groups, const std::string& emission_csv,
                   int num_patches, v1::RelightRequest* request);

}  // namespace relight::cli
