// What `relight luminaires` and `relight upload --luminaires` print about a
// scene's luminaire layout (docs/cli.md, "Luminaire layouts"). Other tools
// read these lines: their words and order only ever grow at the end.
#pragma once

#include <string>

#include "relight/v1/relight.pb.h"

namespace relight::cli {

// One line (no newline) for a layout update that took `elapsed_ms` on this
// side, e.g. "layout v3: 48 luminaires (2 recomputed, 46 reused) in 85.2 ms
// (server: direct 40.1 ms, solves 20.3 ms)".
std::string LayoutUpdateLine(const v1::LayoutStatus& layout, double elapsed_ms);

// The layout as an aligned table: a header line, one line per luminaire
// (name, circuit, photometry file, format, position, aim, spin, multiplier,
// colour, flux and direct flux in lm), and the last line "layout vN: K
// luminaires, total flux F lm". Defaults are shown as they act: an empty
// circuit as the luminaire's name, an unset aim as 0,0,-1, an unset
// multiplier as 1, an unset colour as 1,1,1. Every line ends in a newline.
std::string LayoutTable(const v1::LayoutStatus& layout);

}  // namespace relight::cli
