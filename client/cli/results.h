// Writing relight results for other tools: CSV and JSON per patch, PLY with
// per-vertex colours (MeshLab and Blender read its red/green/blue).
//
// CSV columns: patch, surface, area_m2, cx, cy, cz, nx, ny, nz, b_r, b_g, b_b,
// h_r, h_g, h_b, lux, lux_direct (radiosity B in lm/m^2; incident
// illuminance H in lux, total, per channel; lux = Y of H; lux_direct = Y of
// the part straight from luminaires; surface names are quoted when they need
// it). New columns are only ever appended.
// JSON: {"scene_id", "num_patches", "units", "patches": [{"index", "surface",
// "area_m2", "centroid": [x,y,z], "normal": [x,y,z], "radiosity": [r,g,b],
// "incident": [r,g,b], "lux", "lux_direct"}]}.
// PLY (binary little-endian): the vertex map with x y z, tone-mapped red
// green blue (uchar), and the raw radiosity b_r b_g b_b (float); one face per
// patch (3 or 4 vertices).
#pragma once

#include <algorithm>
#include <array>
#include <functional>
#include <ostream>
#include <span>
#include <string>
#include <vector>

#include "client/client.h"
#include "server/common/status.h"

namespace relight::cli {

enum class ResultFormat { kCsv, kJson, kPly };

// By the extension of `path` (.csv, .json, .ply; "-" is CSV on standard
// output); INVALID_ARGUMENT otherwise.
StatusOr<ResultFormat> ResultFormatOf(const std::string& path);

struct Results {
  std::string scene_id;
  const client::Patches* patches = nullptr;
  std::span<const float> radiosity;         // 3 per patch
  std::span<const float> vertex_radiosity;  // 3 per vertex (PLY only)
  float exposure = 0;                       // PLY colours; <= 0: automatic
  // CSV and JSON only: incident illuminance (RelightResponse.incident*).
  std::span<const float> incident;             // 3 per patch, lux, total
  std::span<const float> incident_lux;         // 1 per patch, Y of incident
  std::span<const float> incident_lux_direct;  // 1 per patch, Y straight from luminaires
};

// Writes `results` to `path` in the format of its extension ("-": CSV on
// standard output), through PATH.tmp and a rename. INTERNAL when the arrays
// do not match the patches (the incident ones for CSV and JSON, the vertex
// radiosity for PLY); UNAVAILABLE when the file cannot be written.
Status WriteResults(const std::string& path, const Results& results);

// Writes what `write` puts on the stream to PATH.tmp, then renames it over
// `path`: a failed write never leaves a truncated file where a good one was
// (the temporary file is removed). UNAVAILABLE naming `path` on failure.
Status WriteFileAtomically(const std::string& path,
                           const std::function<void(std::ostream&)>& write);

// `rows` as a text table for a terminal: each column as wide as its widest
// cell, two spaces between columns, right-aligned where `right` says so
// (numbers), trailing spaces trimmed, one line per row.
template <std::size_t N>
std::string AlignedTable(const std::vector<std::array<std::string, N>>& rows,
                         const std::array<bool, N>& right) {
  std::array<std::size_t, N> width{};
  for (const auto& r : rows) {
    for (std::size_t k = 0; k < N; ++k) width[k] = std::max(width[k], r[k].size());
  }
  std::string out;
  for (const auto& r : rows) {
    std::string line;
    for (std::size_t k = 0; k < N; ++k) {
      const std::string pad(width[k] - r[k].size(), ' ');
      if (k > 0) line += "  ";
      line += right[k] ? pad + r[k] : r[k] + pad;
    }
    while (!line.empty() && line.back() == ' ') line.pop_back();
    out += line + "\n";
  }
  return out;
}

}  // namespace relight::cli
