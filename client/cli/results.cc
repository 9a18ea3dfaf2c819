#include "client/cli/results.h"

#include <bit>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numbers>
#include <vector>

#include "client/render.h"

namespace relight::cli {
namespace {

// Shortest text that reads back as the same float.
std::string Num(float v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", static_cast<double>(v));
  return buf;
}

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string JsonString(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\r':
        out += "\\r";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (c < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          out += buf;
        } else {
          out += static_cast<char>(c);
        }
    }
  }
  return out + "\"";
}

std::string Triple(
    const float* v) {  // appended piecewise: GCC 12 -O3 -Wrestrict false positive otherwise
  std::string out(1, '[');
  for (int k = 0; k < 3; ++k) {
    if (k > 0) out += ',';
    out += Num(v[k]);
  }
  out += ']';
  return out;
}

void WriteCsv(std::ostream& out, const Results& r) {
  const client::Patches& p = *r.patches;
  out << "patch,surface,area_m2,cx,cy,cz,nx,ny,nz,b_r,b_g,b_b,h_r,h_g,h_b,lux,lux_direct\n";
  for (int i = 0; i < p.num_patches; ++i) {
    const auto k = static_cast<std::size_t>(i);
    out << i << ',' << CsvField(p.surface_name(i)) << ',' << Num(p.areas_m2[k]);
    for (int c = 0; c < 3; ++c) out << ',' << Num(p.centroids[3 * k + static_cast<std::size_t>(c)]);
    for (int c = 0; c < 3; ++c) out << ',' << Num(p.normals[3 * k + static_cast<std::size_t>(c)]);
    for (int c = 0; c < 3; ++c) out << ',' << Num(r.radiosity[3 * k + static_cast<std::size_t>(c)]);
    for (int c = 0; c < 3; ++c) out << ',' << Num(r.incident[3 * k + static_cast<std::size_t>(c)]);
    out << ',' << Num(r.incident_lux[k]) << ',' << Num(r.incident_lux_direct[k]) << '\n';
  }
}

void WriteJson(std::ostream& out, const Results& r) {
  const client::Patches& p = *r.patches;
  out << "{\"scene_id\":" << JsonString(r.scene_id) << ",\"num_patches\":" << p.num_patches
      << ",\"units\":{\"length\":\"m\",\"area\":\"m^2\",\"radiosity\":\"lm/m^2\","
         "\"incident\":\"lux\"},\"patches\":[\n";
  for (int i = 0; i < p.num_patches; ++i) {
    const auto k = static_cast<std::size_t>(i);
    out << "{\"index\":" << i << ",\"surface\":" << JsonString(p.surface_name(i))
        << ",\"area_m2\":" << Num(p.areas_m2[k]) << ",\"centroid\":" << Triple(&p.centroids[3 * k])
        << ",\"normal\":" << Triple(&p.normals[3 * k])
        << ",\"radiosity\":" << Triple(&r.radiosity[3 * k])
        << ",\"incident\":" << Triple(&r.incident[3 * k]) << ",\"lux\":" << Num(r.incident_lux[k])
        << ",\"lux_direct\":" << Num(r.incident_lux_direct[k]) << "}"
        << (i + 1 < p.num_patches ? ",\n" : "\n");
  }
  out << "]}\n";
}

template <typename T>
void Put(std::ostream& out, T v) {
  static_assert(std::endian::native == std::endian::little,
                "PLY writer assumes a little-endian host");
  out.write(reinterpret_cast<const char*>(&v), sizeof v);
}

// REQUIRES: r.vertex_radiosity holds 3 values per vertex.
void WritePly(std::ostream& out, const Results& r) {
  const client::Patches& p = *r.patches;
  const auto nv = static_cast<std::size_t>(p.num_vertices());
  std::vector<float> radiance(r.vertex_radiosity.begin(), r.vertex_radiosity.end());
  for (float& v : radiance) v *= static_cast<float>(std::numbers::inv_pi);
  const float exposure = r.exposure > 0 ? r.exposure : client::AutoExposure(radiance);
  out << "ply\nformat binary_little_endian 1.0\n"
      << "comment relight scene " << r.scene_id
      << "; b_* radiosity lm/m^2; colours tone-mapped, exposure " << Num(exposure) << "\n"
      << "element vertex " << nv << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      << "property float b_r\nproperty float b_g\nproperty float b_b\n"
      << "element face " << p.num_patches << "\n"
      << "property list uchar int vertex_indices\nend_header\n";
  for (std::size_t v = 0; v < nv; ++v) {
    for (int c = 0; c < 3; ++c) Put(out, p.vertex_positions[3 * v + static_cast<std::size_t>(c)]);
    for (int c = 0; c < 3; ++c)
      Put(out, client::ToneMapChannel(radiance[3 * v + static_cast<std::size_t>(c)], exposure));
    for (int c = 0; c < 3; ++c) Put(out, r.vertex_radiosity[3 * v + static_cast<std::size_t>(c)]);
  }
  for (int i = 0; i < p.num_patches; ++i) {
    const int corners = p.is_triangle(i) ? 3 : 4;
    Put(out, static_cast<uint8_t>(corners));
    for (int k = 0; k < corners; ++k) {
      Put(out,
          static_cast<int32_t>(
              p.patch_vertices[4 * static_cast<std::size_t>(i) + static_cast<std::size_t>(k)]));
    }
  }
}

}  // namespace

StatusOr<ResultFormat> ResultFormatOf(const std::string& path) {
  if (path == "-") return ResultFormat::kCsv;
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".csv") return ResultFormat::kCsv;
  if (ext == ".json") return ResultFormat::kJson;
  if (ext == ".ply") return ResultFormat::kPly;
  return InvalidArgumentError("-o " + path + ": unknown output format \"" + ext +
                              "\" (expected .csv, .json or .ply)");
}

Status WriteResults(const std::string& path, const Results& r) {
  RELIGHT_ASSIGN_OR_RETURN(ResultFormat format, ResultFormatOf(path));
  if (r.patches == nullptr ||
      r.radiosity.size() != 3 * static_cast<std::size_t>(r.patches->num_patches)) {
    return InternalError("results do not match the patches");
  }
  const auto n = static_cast<std::size_t>(r.patches->num_patches);
  if (format != ResultFormat::kPly && (r.incident.size() != 3 * n || r.incident_lux.size() != n ||
                                       r.incident_lux_direct.size() != n)) {
    return InternalError("CSV and JSON need incident illuminance: got " +
                         std::to_string(r.incident.size()) + ", " +
                         std::to_string(r.incident_lux.size()) + " and " +
                         std::to_string(r.incident_lux_direct.size()) + " values for " +
                         std::to_string(n) + " patches");
  }
  if (format == ResultFormat::kPly &&
      r.vertex_radiosity.size() != 3 * static_cast<std::size_t>(r.patches->num_vertices())) {
    return InternalError("PLY needs vertex radiosity: got " +
                         std::to_string(r.vertex_radiosity.size()) + " values for " +
                         std::to_string(r.patches->num_vertices()) + " vertices");
  }
  if (path == "-") {
    WriteCsv(std::cout, r);
    std::cout.flush();
    return std::cout ? OkStatus() : UnavailableError("cannot write standard output");
  }
  switch (format) {
    case ResultFormat::kCsv:
      return WriteFileAtomically(path, [&](std::ostream& out) { WriteCsv(out, r); });
    case ResultFormat::kJson:
      return WriteFileAtomically(path, [&](std::ostream& out) { WriteJson(out, r); });
    case ResultFormat::kPly:
      return WriteFileAtomically(path, [&](std::ostream& out) { WritePly(out, r); });
  }
  return InternalError("unknown result format");
}

Status WriteFileAtomically(const std::string& path,
                           const std::function<void(std::ostream&)>& write) {
  // Written next to the target and renamed over it: a failed write never
  // leaves a truncated file where a good one was.
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return UnavailableError("cannot write " + path + ": " + std::strerror(errno));
    write(out);
    out.flush();
    if (!out) {
      std::remove(tmp.c_str());
      return UnavailableError("cannot write " + path + ": " + std::strerror(errno));
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    return UnavailableError("cannot write " + path + ": " + ec.message());
  }
  return OkStatus();
}

}  // namespace relight::cli
