// What `relight illuminance` and `relight grid` read from flags, write and
// print (docs/cli.md, "Illuminance at points and grids"). Other tools read
// these lines and files: their words, columns and order only ever grow at
// the end.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"

namespace relight::cli {

// The last line of `relight illuminance`'s standard output (no newline):
// "Em=E Emin=E Emax=E U0=U", each value printf's %.6g of
// IlluminanceStats.em, emin, emax and u0.
std::string StatsLine(const v1::IlluminanceStats& stats);

// The header of the illuminance CSV (no newline).
inline constexpr const char* kIlluminanceCsvHeader = "x,y,z,e_direct,e_indirect,e,e_r,e_g,e_b";

// CalcResult `result` checked against `num_points` points: the name asked
// for, and lux, lux_direct (1 per point) and, when the request asked for
// RGB (RelightRequest.calculations_rgb), e (3 per point; else none).
// DATA_LOSS naming the first mismatch (a server bug, or one older than the
// API).
Status CheckCalcResult(const v1::CalcResult& result, const std::string& name, int num_points,
                       bool rgb);

// Writes the illuminance CSV (through PATH.tmp and a rename): the header,
// then one line per point: x,y,z from `positions_m` (3 per point, metres),
// e_direct = lux_direct, e_indirect = lux - lux_direct (never below 0: the
// two are rounded apart), e = lux (Y, lux), e_r,e_g,e_b = e. Every number
// is the shortest text that reads back as the same double (positions) or
// float (illuminance). REQUIRES: CheckCalcResult passed. UNAVAILABLE
// naming the path when it cannot be written.
Status WriteIlluminanceCsv(const std::string& path, std::span<const double> positions_m,
                           const v1::CalcResult& result);

// --workplane's --area in the scene's axes without the up axis, in their
// order (x,y for up z; x,z for up y; y,z for up x): "A0,B0,A1,B1" with
// A0 < A1 and B0 < B1, into WorkPlane.area in plan coordinates (the
// proto's cyclic order: for up y that is z, x, so the pairs swap).
// INVALID_ARGUMENT naming --area otherwise.
StatusOr<std::vector<double>> ParseArea(const std::string& text, v1::UpAxis up);

// --up for a work plane: x, y or z (also +x, +y, +z). INVALID_ARGUMENT
// naming the value otherwise (a work plane faces up: no negative axes).
StatusOr<v1::UpAxis> ParseWorkPlaneUp(const std::string& text);

// The line `relight grid SCENE add` prints for the object `name` of an
// UpdateCalculations answer that took `elapsed_ms` here (no newline), e.g.
// "grid desk: 300 points, 20 x 15 cells of 0.25 x 0.25 m (spacing 0.25 m,
// 18.75 m^2) in 950.2 ms (server: gather 0.812 s, direct 0.051 s, 24000
// pairs, 80 patches seen)". NOT_FOUND when the answer lacks the object.
StatusOr<std::string> GridAddLine(const v1::CalculationsStatus& status, const std::string& name,
                                  double elapsed_ms);

// The objects as an aligned table (every line ends in a newline): the
// header "NAME KIND POINTS SPACING_M AREA_M2 CELLS PLACE", then one line per
// object. KIND is points, workplane, plane or surface; SPACING_M the spacing
// used (- for points), AREA_M2 what the points stand for (- for points),
// CELLS NUxNV (- for points), PLACE where it is, without blanks:
// workplane "z=0.8:0,0,4,5" (up axis = height, then the area as --area
// takes it, "scene" for the scene's bounding box, "polygon:N" for N
// vertices), plane "origin=X,Y,Z:u=X,Y,Z:v=X,Y,Z", surface
// "NAME:offset=M", points "-". An empty list is the header alone.
std::string CalculationsTable(const v1::CalculationsStatus& status);

}  // namespace relight::cli
