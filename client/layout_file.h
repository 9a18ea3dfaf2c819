// Luminaire layout files for clients: a CSV of luminaires into the
// v1::Luminaire messages of an UpdateLayoutRequest (docs/cli.md, "Luminaire
// layouts", is the user-facing description).
//
// The format: a header line naming the columns (any order), then one
// luminaire a line. Blank lines and lines whose first non-blank character is
// '#' are skipped; a field may be quoted ("a, b"; "" is a quote inside
// quotes); blanks around a field are dropped; a UTF-8 byte-order mark and
// CRLF line ends are accepted.
//
//   column       required  meaning
//   name         yes       unique, non-empty
//   circuit      no        dimming circuit; empty = the luminaire's own name
//   photometry   yes       FILE.ies or FILE.ldt (by extension, any case;
//                          relative to the layout file's folder), or
//                          isotropic:LUMENS
//   x, y, z      yes       the photometric centre, metres
//   aim_x/y/z    no        gamma = 0 direction; all three empty or (0, 0, 0):
//                          straight down, -up for the scene's up axis
//   spin_deg     no        turn about the aim, degrees; empty = 0
//   multiplier   no        intensity scale >= 0; empty = unset (1)
//   r, g, b      no        linear RGB scale >= 0; all empty = unset (white)
// aim_x, aim_y, aim_z come as a set, as do r, g, b.
//
// A straight-down aim is always sent explicitly, as -up: the server's own
// default for an unset aim is (0, 0, -1), right only for z-up scenes, and an
// explicit wire keeps the request meaning the same whoever reads it.
//
// Each photometric file is read once however many luminaires use it (each
// luminaire's message still carries the text: the wire wants it so).
//
// Thread safety: the functions keep no state; they may run on many threads.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"
#include "server/common/vec3.h"

namespace relight::client {

// Reads a photometric file's text by path. On failure the Status message is
// the reason only (e.g. strerror's): the caller adds the path and line.
using PhotometryReader = std::function<StatusOr<std::string>(const std::string& path)>;

// The up axis of a scene whose format says none: +z, as the server assumes.
inline constexpr Vec3 kZUp{0, 0, 1};

// Parses layout text. `layout_name` is used in messages only; relative
// photometry paths are joined to `base_dir` ("" = as given) and read through
// `read`. `up` is the scene's up axis (REQUIRES: a unit vector): a
// luminaire whose aim is empty or (0, 0, 0) gets aim = -up. Returns the
// luminaires in file order on success (none for a file with only a header),
// every one with its aim set. Errors are INVALID_ARGUMENT as
// "LAYOUT: line N: column COL: what is wrong" for: no header, an unknown,
// repeated or missing required column (line of the header), a line with more
// fields than the header, a bad or non-finite number, a negative multiplier
// or colour, a partial aim or colour, an empty or repeated name, an empty or
// unknown photometry, and a photometric file that cannot be read (naming
// its path as joined).
StatusOr<std::vector<v1::Luminaire>> ParseLayoutText(const std::string& text,
                                                     const std::string& layout_name,
                                                     const std::string& base_dir,
                                                     const PhotometryReader& read, Vec3 up = kZUp);

// Reads the layout file at `path` (photometry relative to its folder, read
// from disk), with `up` as for ParseLayoutText. NOT_FOUND when the layout file itself cannot be
// read; the errors of ParseLayoutText otherwise.
StatusOr<std::vector<v1::Luminaire>> ReadLayoutFile(const std::string& path, Vec3 up = kZUp);

}  // namespace relight::client
