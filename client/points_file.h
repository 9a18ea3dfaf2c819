// Calculation-point files for clients: a CSV of points and normals into the
// v1::PointSet of a calculation object (docs/cli.md, "Illuminance at points
// and grids", is the user-facing description), and the content-addressed
// name under which such a set is stored on the server.
//
// The format: the header line x,y,z,nx,ny,nz (the six names, each once, in
// any order), then one point a line: its position in metres and the normal
// of the plane whose illuminance is measured there. Blank lines and lines
// whose first non-blank character is '#' are skipped; blanks around a field
// are dropped; a UTF-8 byte-order mark and CRLF line ends are accepted.
// Numbers are decimal (a leading '+' allowed), finite, read as doubles
// locale-independently. A normal must have length 1 within 1% (typed
// three-digit unit vectors such as 0.707,0,0.707 pass; 0,0,10 is a typo and
// is refused); it is sent normalized.
//
// Thread safety: the functions keep no state; they may run on many threads.
#pragma once

#include <string>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"

namespace relight::client {

// Parses point-file text. `file_name` is used in messages only. Returns the
// points in file order (3 positions and 3 unit normals each). Errors are
// INVALID_ARGUMENT as "FILE: line N: column COL: what is wrong" for: no
// header, an unknown, repeated or missing column (line of the header), a
// line with more or fewer fields than the header, an empty field, a bad or
// non-finite number, a zero normal or one whose length is not 1 within 1%,
// and a file with no points (the header's line).
StatusOr<v1::PointSet> ParsePointsText(const std::string& text, const std::string& file_name);

// Reads the point file at `path`: NOT_FOUND when it cannot be read, the
// errors of ParsePointsText otherwise.
StatusOr<v1::PointSet> ReadPointsFile(const std::string& path);

// "points-" and 16 lower-case hex digits of the XXH3-64 of the set's exact
// doubles (the point count, then every position and normal as its IEEE
// bytes, little-endian): the same points give the same name on every
// machine, so a second run finds the server's precomputed object, and
// different points (even by one bit) get different names.
std::string PointSetName(const v1::PointSet& points);

}  // namespace relight::client
