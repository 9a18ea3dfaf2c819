#include "client/scene_import.h"

#include <tiny_obj_loader.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <set>
#include <sstream>
#include <unordered_map>
#include <utility>

#include "server/common/vec3.h"

namespace relight::client {
namespace {

// ---------------------------------------------------------------------------
// Text helpers. Lines are split exactly as tinyobjloader's safeGetline does
// ("\n", "\r\n" and a lone "\r" end a line), so our line numbers are its.

std::vector<std::string_view> SplitLines(std::string_view text) {
  std::vector<std::string_view> lines;
  std::size_t start = 0;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] != '\n' && text[i] != '\r') continue;
    lines.push_back(text.substr(start, i - start));
    if (text[i] == '\r' && i + 1 < text.size() && text[i + 1] == '\n') ++i;
    start = i + 1;
  }
  if (start < text.size()) lines.push_back(text.substr(start));
  return lines;
}

// A UTF-8 byte order mark (some Windows exporters write one) is not text.
void StripBom(std::string* text) {
  if (text->rfind("\xEF\xBB\xBF", 0) == 0) text->erase(0, 3);
}

bool IsBlank(char c) { return c == ' ' || c == '\t'; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsBlank(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsBlank(s.back())) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> Tokens(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && IsBlank(s[i])) ++i;
    const std::size_t start = i;
    while (i < s.size() && !IsBlank(s[i])) ++i;
    if (i > start) out.push_back(s.substr(start, i - start));
  }
  return out;
}

// The rest of a statement after its keyword, trimmed.
std::string_view Rest(std::string_view line, std::string_view keyword) {
  line = Trim(line);
  return Trim(line.substr(keyword.size()));
}

bool IsDigit(char c) { return c >= '0' && c <= '9'; }

// A decimal number as a whole token: [+-] (digits [. digits] | . digits)
// [e [+-] digits]. tinyobjloader reads the longest such prefix of a token and
// silently uses 0 for a token without one; requiring the whole token keeps
// "1.5x" and "nan" from being read as something else.
std::optional<double> ParseNumber(std::string_view t) {
  std::size_t i = 0;
  if (i < t.size() && (t[i] == '+' || t[i] == '-')) ++i;
  std::size_t digits = 0;
  while (i < t.size() && IsDigit(t[i])) ++i, ++digits;
  if (i < t.size() && t[i] == '.') {
    ++i;
    while (i < t.size() && IsDigit(t[i])) ++i, ++digits;
  }
  if (digits == 0) return std::nullopt;
  if (i < t.size() && (t[i] == 'e' || t[i] == 'E')) {
    ++i;
    if (i < t.size() && (t[i] == '+' || t[i] == '-')) ++i;
    std::size_t exp_digits = 0;
    while (i < t.size() && IsDigit(t[i])) ++i, ++exp_digits;
    if (exp_digits == 0) return std::nullopt;
  }
  if (i != t.size()) return std::nullopt;
  // from_chars: locale-independent, like tinyobjloader's own parser; it takes
  // no leading '+'.
  if (t.front() == '+') t.remove_prefix(1);
  double v = 0;
  const auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (ec != std::errc() || end != t.data() + t.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

// A non-zero int as tinyobjloader's atoi reads it, as a whole token.
std::optional<int> ParseIndex(std::string_view t) {
  std::size_t i = 0;
  bool negative = false;
  if (i < t.size() && (t[i] == '+' || t[i] == '-')) negative = t[i++] == '-';
  if (i == t.size()) return std::nullopt;
  int64_t v = 0;
  for (; i < t.size(); ++i) {
    if (!IsDigit(t[i])) return std::nullopt;
    v = v * 10 + (t[i] - '0');
    if (v > std::numeric_limits<int32_t>::max()) return std::nullopt;
  }
  return static_cast<int>(negative ? -v : v);
}

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

std::string Quote(std::string_view s) { return "\"" + std::string(s) + "\""; }

std::string Where(std::string_view file, std::size_t line) {
  return std::string(file) + ":" + std::to_string(line);
}

Status LineError(std::string_view file, std::size_t line, const std::string& message) {
  return InvalidArgumentError(Where(file, line) + ": " + message);
}

// ---------------------------------------------------------------------------
// OBJ scan: checks every statement tinyobjloader would accept loosely and
// records what the import needs with line numbers.

struct ScannedFace {
  std::size_t line = 0;
  int usemtl = -1;  // index into ObjScan::usemtls; -1: no material
  int group = -1;   // index into ObjScan::groups; -1: no `o`/`g` name
};

struct ObjScan {
  std::vector<ScannedFace> faces;
  std::vector<std::pair<std::string, std::size_t>> usemtls;  // name, line
  std::vector<std::pair<std::string, std::size_t>> mtllibs;  // name, line
  std::vector<std::string> groups;
  std::size_t num_vertices = 0;
  std::size_t num_lines = 0;
};

// OBJ statements that carry nothing relight uses; tinyobjloader parses or
// skips them.
bool IsIgnoredObjStatement(std::string_view k) {
  static constexpr std::string_view kIgnored[] = {
      "vt",     "vn",    "vp",       "s",        "mg",         "lod",      "usemap",
      "maplib", "bevel", "c_interp", "d_interp", "shadow_obj", "trace_obj"};
  for (std::string_view i : kIgnored) {
    if (k == i) return true;
  }
  return false;
}

// Checks one `f` vertex token (v, v/t, v//n, v/t/n); returns the vertex index.
std::optional<int> FaceVertex(std::string_view token) {
  std::vector<std::string_view> parts;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= token.size(); ++i) {
    if (i == token.size() || token[i] == '/') {
      parts.push_back(token.substr(start, i - start));
      start = i + 1;
    }
  }
  if (parts.size() > 3) return std::nullopt;
  for (std::size_t p = 0; p < parts.size(); ++p) {
    if (p == 1 && parts.size() == 3 && parts[1].empty()) continue;  // v//n
    const std::optional<int> v = ParseIndex(parts[p]);
    if (!v || *v == 0) return std::nullopt;
  }
  return ParseIndex(parts[0]);
}

StatusOr<ObjScan> ScanObj(std::string_view file, std::string_view text, double metres_per_unit) {
  ObjScan scan;
  std::unordered_map<std::string, int> group_index;
  int current_usemtl = -1;
  int current_group = -1;
  // Positive indices above the vertex count so far: legal if the vertex
  // comes later in the file; checked against the total at the end.
  struct ForwardRef {
    std::size_t line, face;
    int vertex;
  };
  std::vector<ForwardRef> forward_refs;
  const std::vector<std::string_view> lines = SplitLines(text);
  scan.num_lines = lines.size();
  for (std::size_t n = 0; n < lines.size(); ++n) {
    const std::size_t line = n + 1;
    const std::vector<std::string_view> tok = Tokens(lines[n]);
    if (tok.empty() || tok[0].front() == '#') continue;
    const std::string_view k = tok[0];
    if (k == "v") {
      if (tok.size() != 4 && tok.size() != 5 && tok.size() != 7) {
        return LineError(file, line,
                         "vertex " + std::to_string(scan.num_vertices + 1) +
                             ": expected x y z [w] or x y z r g b, got " +
                             std::to_string(tok.size() - 1) + " values");
      }
      for (std::size_t i = 1; i < tok.size(); ++i) {
        const std::optional<double> v = ParseNumber(tok[i]);
        if (!v) {
          return LineError(file, line,
                           "vertex " + std::to_string(scan.num_vertices + 1) + ": " +
                               Quote(tok[i]) + " is not a finite number");
        }
        if (i <= 3 && std::abs(*v * metres_per_unit) > std::numeric_limits<float>::max()) {
          return LineError(file, line,
                           "vertex " + std::to_string(scan.num_vertices + 1) + ": coordinate " +
                               Num(*v) + " does not fit a float");
        }
      }
      ++scan.num_vertices;
    } else if (k == "f") {
      const std::size_t count = tok.size() - 1;
      const std::string face = "face " + std::to_string(scan.faces.size() + 1);
      if (count < 3) {
        return LineError(file, line,
                         face + ": " + std::to_string(count) + " vertices, at least 3 needed");
      }
      // tinyobjloader stores vertex counts in an unsigned char.
      if (count > 255) {
        return LineError(file, line,
                         face + ": " + std::to_string(count) + " vertices, at most 255 supported");
      }
      for (std::size_t i = 1; i < tok.size(); ++i) {
        const std::optional<int> v = FaceVertex(tok[i]);
        if (!v) {
          return LineError(file, line,
                           face + ": " + Quote(tok[i]) +
                               " is not a vertex reference (v, v/t, v//n or v/t/n; indices "
                               "are non-zero integers)");
        }
        const int64_t have = static_cast<int64_t>(scan.num_vertices);
        if (*v < 0 && -static_cast<int64_t>(*v) > have) {
          return LineError(file, line,
                           face + ": relative vertex index " + std::to_string(*v) +
                               " reaches before the first vertex (" + std::to_string(have) +
                               " so far)");
        }
        if (*v > have) forward_refs.push_back({line, scan.faces.size() + 1, *v});
      }
      scan.faces.push_back({line, current_usemtl, current_group});
    } else if (k == "l" || k == "p") {
      // Ignored, but tinyobjloader parses their indices and fails on a 0.
      for (std::size_t i = 1; i < tok.size(); ++i) {
        if (!FaceVertex(tok[i])) {
          return LineError(file, line,
                           std::string(k == "l" ? "line" : "point") + ": " + Quote(tok[i]) +
                               " is not a vertex reference");
        }
      }
    } else if (k == "usemtl") {
      const std::string_view name = Rest(lines[n], k);
      if (name.empty()) return LineError(file, line, "usemtl without a material name");
      scan.usemtls.emplace_back(std::string(name), line);
      current_usemtl = static_cast<int>(scan.usemtls.size()) - 1;
    } else if (k == "mtllib") {
      if (tok.size() < 2) return LineError(file, line, "mtllib without a file name");
      for (std::size_t i = 1; i < tok.size(); ++i) scan.mtllibs.emplace_back(tok[i], line);
    } else if (k == "o" || k == "g") {
      // As tinyobjloader names shapes: `o` takes the rest of the line, `g`
      // its names joined by one space; an empty name leaves the group.
      std::string name;
      if (k == "o") {
        name = Rest(lines[n], k);
      } else {
        for (std::size_t i = 1; i < tok.size(); ++i) {
          if (i > 1) name += ' ';
          name += tok[i];
        }
      }
      if (name.empty()) {
        current_group = -1;
      } else {
        auto [it, inserted] = group_index.emplace(name, static_cast<int>(scan.groups.size()));
        if (inserted) scan.groups.push_back(name);
        current_group = it->second;
      }
    } else if (!IsIgnoredObjStatement(k)) {
      return LineError(file, line,
                       "unknown or unsupported statement " + Quote(k) +
                           " (relight reads v, f, o, g, usemtl, mtllib)");
    }
  }
  for (const ForwardRef& r : forward_refs) {
    if (static_cast<std::size_t>(r.vertex) > scan.num_vertices) {
      return LineError(file, r.line,
                       "face " + std::to_string(r.face) + ": vertex index " +
                           std::to_string(r.vertex) + " is out of range [1, " +
                           std::to_string(scan.num_vertices) + "]");
    }
  }
  if (scan.faces.empty()) {
    return LineError(file, std::max<std::size_t>(1, scan.num_lines),
                     "end of file: no faces (" + std::to_string(scan.num_vertices) + " vertices)");
  }
  return scan;
}

// ---------------------------------------------------------------------------
// MTL scan: names, line numbers and syntax of what relight reads (newmtl,
// Kd, Ke); the values come from tinyobjloader's LoadMtl of the same text.

struct ScannedMaterial {
  std::string name;
  std::string file;
  std::size_t newmtl_line = 0;
  std::size_t kd_line = 0;  // 0: no Kd
  std::size_t ke_line = 0;  // 0: no Ke
};

Status ScanMtl(const std::string& file, std::string_view text,
               std::vector<ScannedMaterial>* materials) {
  const std::vector<std::string_view> lines = SplitLines(text);
  std::optional<std::size_t> current;  // index into *materials of the open newmtl
  for (std::size_t n = 0; n < lines.size(); ++n) {
    const std::size_t line = n + 1;
    const std::vector<std::string_view> tok = Tokens(lines[n]);
    if (tok.empty() || tok[0].front() == '#') continue;
    const std::string_view k = tok[0];
    if (k == "newmtl") {
      const std::string_view name = Rest(lines[n], k);
      if (name.empty()) return LineError(file, line, "newmtl without a material name");
      materials->push_back({std::string(name), file, line, 0, 0});
      current = materials->size() - 1;
    } else if (k == "Kd" || k == "Ke") {
      if (!current) return LineError(file, line, std::string(k) + " before the first newmtl");
      ScannedMaterial& m = (*materials)[*current];
      const std::string what = "material " + Quote(m.name) + ": " + std::string(k);
      if (tok.size() != 4) {
        return LineError(
            file, line,
            what + " needs 3 numbers (r g b), got " + std::to_string(tok.size() - 1) + " values");
      }
      for (std::size_t i = 1; i < 4; ++i) {
        if (!ParseNumber(tok[i])) {
          return LineError(file, line, what + ": " + Quote(tok[i]) + " is not a finite number");
        }
      }
      (k == "Kd" ? m.kd_line : m.ke_line) = line;
    }
  }
  return OkStatus();
}

// ---------------------------------------------------------------------------
// The import proper.

// Reads a file named in the OBJ (an MTL) by its name there; NOT_FOUND if it
// cannot. `path` receives the name to use in messages.
using TextLoader = std::function<StatusOr<std::string>(const std::string& name, std::string* path)>;

struct Material {
  ScannedMaterial scanned;
  tinyobj::material_t values;
  std::string surface_name;   // name without the @GROUP suffix
  std::string emitter_group;  // from the suffix or the groups file
};

// 10x tighter than the server's default (SceneLimits::max_quad_nonplanarity_rel
// = 1e-4), so a quad kept here is never rejected there as non-planar (both
// measure against the same NewellNormal).
constexpr double kQuadPlanarityRel = 1e-5;

bool QuadIsPlanarAndConvex(const std::vector<Vec3>& p) {
  const Vec3 n = NewellNormal(p, static_cast<int>(p.size()));
  const double len = Length(n);
  if (len == 0) return false;
  const Vec3 u = Normalize(n);
  const Vec3 c = 0.25 * (p[0] + p[1] + p[2] + p[3]);
  const double diagonal = std::max(Length(p[2] - p[0]), Length(p[3] - p[1]));
  for (const Vec3& v : p) {
    if (std::abs(Dot(v - c, u)) > kQuadPlanarityRel * diagonal) return false;
  }
  for (std::size_t i = 0; i < 4; ++i) {
    const Vec3 e0 = p[(i + 1) % 4] - p[i];
    const Vec3 e1 = p[(i + 2) % 4] - p[(i + 1) % 4];
    if (Dot(Cross(e0, e1), u) <= 0) return false;
  }
  return true;
}

// Splits quad 0123 along the diagonal that leaves both triangles facing the
// quad's way (the one through the reflex vertex of a concave quad); the
// shorter one when both do. A bow-tie or degenerate quad gets 0-2 and is
// left to the server's validation.
std::array<std::array<int, 3>, 2> SplitQuad(const std::vector<Vec3>& p) {
  const Vec3 n = NewellNormal(p, static_cast<int>(p.size()));
  auto facing = [&](int a, int b, int c) { return Dot(Cross(p[b] - p[a], p[c] - p[a]), n) > 0; };
  const bool d02 = facing(0, 1, 2) && facing(0, 2, 3);
  const bool d13 = facing(0, 1, 3) && facing(1, 2, 3);
  const bool use13 = d13 && (!d02 || Length(p[3] - p[1]) < Length(p[2] - p[0]));
  if (use13) return {{{0, 1, 3}, {1, 2, 3}}};
  return {{{0, 1, 2}, {0, 2, 3}}};
}

class Importer {
 public:
  Importer(const ObjImportOptions& options, std::string obj_name)
      : options_(options), obj_name_(std::move(obj_name)) {}

  StatusOr<ImportedScene> Run(std::string obj_text, const TextLoader& load_mtl,
                              const std::optional<std::pair<std::string, std::string>>& groups) {
    StripBom(&obj_text);
    const double scale = MetresPerUnit(options_.unit);
    RELIGHT_ASSIGN_OR_RETURN(scan_, ScanObj(obj_name_, obj_text, scale));
    RELIGHT_RETURN_IF_ERROR(LoadMaterials(load_mtl));
    if (groups) {
      std::string text = groups->second;
      StripBom(&text);
      RELIGHT_RETURN_IF_ERROR(ApplyGroupsFile(groups->first, text));
      result_.groups_file = groups->first;
    }
    RELIGHT_RETURN_IF_ERROR(ParseGeometry(obj_text, scale));
    RELIGHT_RETURN_IF_ERROR(BuildSurfacesAndFaces());
    return std::move(result_);
  }

 private:
  Status LoadMaterials(const TextLoader& load_mtl) {
    std::vector<ScannedMaterial> scanned;
    std::vector<tinyobj::material_t> values;
    std::set<std::string> loaded;
    for (const auto& [name, line] : scan_.mtllibs) {
      if (!loaded.insert(name).second) continue;
      std::string path;
      StatusOr<std::string> text = load_mtl(name, &path);
      if (!text.ok()) {
        return Status(text.status().code(), Where(obj_name_, line) + ": mtllib " + Quote(name) +
                                                ": " + text.status().message());
      }
      StripBom(&*text);
      mtl_files_.push_back(path);
      const std::size_t before = scanned.size();
      RELIGHT_RETURN_IF_ERROR(ScanMtl(path, *text, &scanned));
      if (scanned.size() == before) continue;  // LoadMtl would invent an unnamed material
      std::istringstream stream(*text);
      std::map<std::string, int> unused_map;
      std::string warn, err;
      tinyobj::LoadMtl(&unused_map, &values, &stream, &warn, &err);
      for (std::string_view w : SplitLines(warn)) {
        if (!Trim(w).empty()) result_.warnings.push_back(path + ": " + std::string(w));
      }
      if (!err.empty())
        return InvalidArgumentError(path + ": tinyobjloader: " + std::string(Trim(err)));
    }
    if (values.size() != scanned.size()) {
      return InternalError("MTL scan found " + std::to_string(scanned.size()) +
                           " materials, tinyobjloader " + std::to_string(values.size()));
    }
    for (std::size_t i = 0; i < scanned.size(); ++i) {
      const ScannedMaterial& s = scanned[i];
      auto [it, inserted] = material_index_.emplace(s.name, static_cast<int>(materials_.size()));
      if (!inserted) {
        const ScannedMaterial& first = materials_[static_cast<std::size_t>(it->second)].scanned;
        return LineError(s.file, s.newmtl_line,
                         "material " + Quote(s.name) + " is already defined at " +
                             Where(first.file, first.newmtl_line));
      }
      Material m{s, values[i], s.name, ""};
      // NAME@GROUP: surface NAME in emitter group GROUP (the last '@' splits).
      const std::size_t at = s.name.rfind('@');
      if (at != std::string::npos) {
        m.surface_name = s.name.substr(0, at);
        m.emitter_group = s.name.substr(at + 1);
        if (m.surface_name.empty() || m.emitter_group.empty()) {
          return LineError(
              s.file, s.newmtl_line,
              "material " + Quote(s.name) + ": NAME@GROUP needs a non-empty name and group");
        }
      }
      materials_.push_back(std::move(m));
    }
    return OkStatus();
  }

  std::string MtlFileList() const {
    if (mtl_files_.empty()) return "no mtllib is given";
    std::string out;
    for (const std::string& f : mtl_files_) out += (out.empty() ? "" : ", ") + f;
    return "not defined in " + out;
  }

  // Lines "MATERIAL GROUP"; '#' starts a comment.
  Status ApplyGroupsFile(const std::string& file, std::string_view text) {
    std::map<std::string, std::size_t> seen;
    const std::vector<std::string_view> lines = SplitLines(text);
    for (std::size_t n = 0; n < lines.size(); ++n) {
      const std::size_t line = n + 1;
      const std::vector<std::string_view> tok = Tokens(lines[n].substr(0, lines[n].find('#')));
      if (tok.empty()) continue;
      if (tok.size() != 2) {
        return LineError(
            file, line,
            "expected \"MATERIAL GROUP\", got " + std::to_string(tok.size()) + " fields");
      }
      const std::string name(tok[0]);
      const std::string group(tok[1]);
      auto it = material_index_.find(name);
      if (it == material_index_.end()) {
        return LineError(file, line, "material " + Quote(name) + ": " + MtlFileList());
      }
      if (auto [s, inserted] = seen.emplace(name, line); !inserted) {
        return LineError(file, line,
                         "material " + Quote(name) + " is already assigned at line " +
                             std::to_string(s->second));
      }
      Material& m = materials_[static_cast<std::size_t>(it->second)];
      if (!m.emitter_group.empty() && m.emitter_group != group) {
        return LineError(file, line,
                         "material " + Quote(name) + ": group " + Quote(group) +
                             " contradicts the group " + Quote(m.emitter_group) + " in its name");
      }
      m.emitter_group = group;
    }
    return OkStatus();
  }

  Status ParseGeometry(const std::string& obj_text, double scale) {
    std::istringstream stream(obj_text);
    std::vector<tinyobj::material_t> no_materials;
    std::string warn, err;
    // No MaterialReader: MTLs are loaded above, and `usemtl` is resolved by
    // name from the scan (tinyobjloader resolves it against the MTLs loaded so
    // far and warns about every usemtl without one, so its warnings are
    // dropped: every case they cover is an error of the scan already).
    const bool ok = tinyobj::LoadObj(&attrib_, &shapes_, &no_materials, &warn, &err, &stream,
                                     /*readMatFn=*/nullptr, /*triangulate=*/false,
                                     /*default_vcols_fallback=*/false);
    if (!ok || !err.empty()) {
      // The scan rejects what tinyobjloader fails on; this is a backstop. Its
      // messages name the line ("... line 12.)").
      const std::vector<std::string_view> lines = SplitLines(err);
      return InvalidArgumentError(obj_name_ + ": tinyobjloader: " +
                                  (lines.empty() ? "parse error" : std::string(lines[0])));
    }
    if (attrib_.vertices.size() != 3 * scan_.num_vertices) {
      return InternalError("OBJ scan found " + std::to_string(scan_.num_vertices) +
                           " vertices, tinyobjloader " +
                           std::to_string(attrib_.vertices.size() / 3));
    }
    std::vector<float>& out = result_.scene.vertices;
    out.resize(attrib_.vertices.size());
    for (std::size_t i = 0; i < out.size(); ++i) {
      out[i] = static_cast<float>(static_cast<double>(attrib_.vertices[i]) * scale);
    }
    return OkStatus();
  }

  // Surface key: (group or -1, material or -1); the group is part of the key
  // only when naming by group or when there is no material.
  using Key = std::pair<int, int>;

  Status BuildSurfacesAndFaces() {
    // Per face: its material (resolved by name) and its surface key.
    const std::size_t num_faces = scan_.faces.size();
    std::vector<int> face_material(num_faces, -1);
    std::vector<bool> material_used(materials_.size(), false);
    std::vector<std::set<int>> group_materials(scan_.groups.size());
    for (std::size_t f = 0; f < num_faces; ++f) {
      const ScannedFace& face = scan_.faces[f];
      if (face.usemtl >= 0) {
        const auto& [name, line] = scan_.usemtls[static_cast<std::size_t>(face.usemtl)];
        auto it = material_index_.find(name);
        if (it == material_index_.end()) {
          return LineError(obj_name_, line, "usemtl " + Quote(name) + ": " + MtlFileList());
        }
        face_material[f] = it->second;
        if (!material_used[static_cast<std::size_t>(it->second)]) {
          material_used[static_cast<std::size_t>(it->second)] = true;
          RELIGHT_RETURN_IF_ERROR(CheckMaterial(materials_[static_cast<std::size_t>(it->second)]));
        }
      }
      if (face.group >= 0) {
        group_materials[static_cast<std::size_t>(face.group)].insert(face_material[f]);
      }
    }

    std::map<Key, uint32_t> surface_index;
    std::map<std::string, std::string> name_origin;  // surface name -> who took it
    std::size_t shape = 0;       // tinyobjloader's shapes keep the file's face order
    std::size_t shape_face = 0;  // face within the shape
    std::size_t offset = 0;      // its first index in the shape's indices
    for (std::size_t f = 0; f < num_faces; ++f) {
      const ScannedFace& face = scan_.faces[f];
      const int mat = face_material[f];
      const bool by_group = mat < 0 || options_.naming == SurfaceNaming::kGroup;
      const Key key{by_group ? face.group : -1, mat};
      auto [it, inserted] =
          surface_index.emplace(key, static_cast<uint32_t>(result_.scene.surfaces.size()));
      if (inserted) {
        RELIGHT_RETURN_IF_ERROR(AddSurface(key, face.line, group_materials, &name_origin));
      }

      while (shape < shapes_.size() && shape_face >= shapes_[shape].mesh.num_face_vertices.size()) {
        ++shape;
        shape_face = 0;
        offset = 0;
      }
      if (shape == shapes_.size()) {
        return InternalError("tinyobjloader returned fewer faces than the OBJ has");
      }
      const tinyobj::mesh_t& mesh = shapes_[shape].mesh;
      const std::size_t count = mesh.num_face_vertices[shape_face];
      std::vector<uint32_t> v(count);
      for (std::size_t i = 0; i < count; ++i) {
        const int index = mesh.indices[offset + i].vertex_index;
        if (index < 0 || static_cast<std::size_t>(index) >= scan_.num_vertices) {
          return InternalError(Where(obj_name_, face.line) + ": vertex index out of range");
        }
        v[i] = static_cast<uint32_t>(index);
      }
      offset += count;
      ++shape_face;
      RELIGHT_RETURN_IF_ERROR(EmitFace(it->second, v, face.line, f + 1));
    }
    return OkStatus();
  }

  Status CheckMaterial(const Material& m) {
    const ScannedMaterial& s = m.scanned;
    const std::string what = "material " + Quote(s.name) + ": ";
    const auto& kd = m.values.diffuse;
    const auto& ke = m.values.emission;
    for (int c = 0; c < 3; ++c) {
      // Checked as the float the wire carries: 0.99999999 rounds to 1.
      const float rho = static_cast<float>(kd[c]);
      if (!(rho >= 0.0f && rho < 1.0f)) {
        return LineError(
            s.file, s.kd_line,
            what + "Kd " + Num(kd[0]) + " " + Num(kd[1]) + " " + Num(kd[2]) + " is outside [0, 1)");
      }
      const float e = static_cast<float>(ke[c]);
      if (!(e >= 0.0f && std::isfinite(e))) {
        return LineError(s.file, s.ke_line,
                         what + "Ke " + Num(ke[0]) + " " + Num(ke[1]) + " " + Num(ke[2]) +
                             " is negative or not finite (lm/m^2)");
      }
    }
    return OkStatus();
  }

  Status AddSurface(const Key& key, std::size_t line,
                    const std::vector<std::set<int>>& group_materials,
                    std::map<std::string, std::string>* name_origin) {
    const auto [group, mat] = key;
    const std::string group_name = group >= 0 ? scan_.groups[static_cast<std::size_t>(group)] : "";
    v1::Surface s;
    std::string origin;
    if (mat < 0) {
      s.set_name(group >= 0 ? group_name : "default");
      s.mutable_reflectance()->set_r(options_.default_reflectance[0]);
      s.mutable_reflectance()->set_g(options_.default_reflectance[1]);
      s.mutable_reflectance()->set_b(options_.default_reflectance[2]);
      s.mutable_emission();
      origin = "the faces without a material" +
               (group >= 0 ? " in group " + Quote(group_name) : std::string()) + " (" +
               Where(obj_name_, line) + ")";
    } else {
      const Material& m = materials_[static_cast<std::size_t>(mat)];
      if (group < 0) {
        s.set_name(m.surface_name);
      } else if (group_materials[static_cast<std::size_t>(group)].size() == 1) {
        s.set_name(group_name);
      } else {
        s.set_name(group_name + "/" + m.surface_name);
      }
      s.mutable_reflectance()->set_r(static_cast<float>(m.values.diffuse[0]));
      s.mutable_reflectance()->set_g(static_cast<float>(m.values.diffuse[1]));
      s.mutable_reflectance()->set_b(static_cast<float>(m.values.diffuse[2]));
      s.mutable_emission()->set_r(static_cast<float>(m.values.emission[0]));
      s.mutable_emission()->set_g(static_cast<float>(m.values.emission[1]));
      s.mutable_emission()->set_b(static_cast<float>(m.values.emission[2]));
      s.set_emitter_group(m.emitter_group);
      origin = "material " + Quote(m.scanned.name) +
               (group >= 0 ? " in group " + Quote(group_name) : std::string()) + " (" +
               Where(m.scanned.file, m.scanned.newmtl_line) + ")";
    }
    auto [it, inserted] = name_origin->emplace(s.name(), origin);
    if (!inserted) {
      return LineError(obj_name_, line,
                       "surface name " + Quote(s.name()) + " of " + origin +
                           " is already the name of " + it->second);
    }
    result_.scene.surfaces.push_back(std::move(s));
    return OkStatus();
  }

  void Push(uint32_t surface, uint32_t a, uint32_t b, uint32_t c, uint32_t d) {
    result_.scene.faces.insert(result_.scene.faces.end(), {surface, a, b, c, d});
  }

  Vec3 Position(uint32_t v) const {
    const float* p = &result_.scene.vertices[3 * static_cast<std::size_t>(v)];
    return {p[0], p[1], p[2]};
  }

  Status EmitFace(uint32_t surface, const std::vector<uint32_t>& v, std::size_t line,
                  std::size_t ordinal) {
    constexpr uint32_t kTri = SceneData::kTriangle;
    if (v.size() == 3) {
      Push(surface, v[0], v[1], v[2], kTri);
      return OkStatus();
    }
    std::vector<Vec3> p;
    p.reserve(v.size());
    for (uint32_t i : v) p.push_back(Position(i));
    if (v.size() == 4) {
      if (QuadIsPlanarAndConvex(p)) {
        Push(surface, v[0], v[1], v[2], v[3]);
      } else {
        for (const auto& t : SplitQuad(p)) Push(surface, v[t[0]], v[t[1]], v[t[2]], kTri);
        ++result_.quads_split;
      }
      return OkStatus();
    }
    // Fan from vertex 0. Triangles of (near) zero area (collinear vertices,
    // common where an exporter keeps T-junction vertices) add nothing and are
    // dropped; one facing against the polygon means the fan would overlap.
    ++result_.polygons_triangulated;
    const Vec3 n = NewellNormal(p, static_cast<int>(p.size()));
    const double twice_area = Length(n);
    for (std::size_t i = 1; i + 1 < v.size(); ++i) {
      const double twice_signed =
          twice_area > 0 ? Dot(Cross(p[i] - p[0], p[i + 1] - p[0]), n) / twice_area : 0;
      if (twice_area > 0 && twice_signed < -1e-9 * twice_area) {
        return LineError(obj_name_, line,
                         "face " + std::to_string(ordinal) + ": polygon with " +
                             std::to_string(v.size()) +
                             " vertices is not convex (fan triangulation from its first vertex "
                             "would overlap); triangulate it in the exporter");
      }
      if (twice_area > 0 && twice_signed <= 1e-9 * twice_area) continue;
      Push(surface, v[0], v[i], v[i + 1], kTri);
    }
    return OkStatus();
  }

  const ObjImportOptions& options_;
  const std::string obj_name_;
  ObjScan scan_;
  std::vector<Material> materials_;
  std::map<std::string, int> material_index_;
  std::vector<std::string> mtl_files_;
  tinyobj::attrib_t attrib_;
  std::vector<tinyobj::shape_t> shapes_;
  ImportedScene result_;
};

StatusOr<std::string> ReadFile(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return NotFoundError(path + ": is a directory");
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError("cannot read " + path + ": " + std::strerror(errno));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return NotFoundError("cannot read " + path + ": " + std::strerror(errno));
  return text.str();
}

}  // namespace

StatusOr<LengthUnit> ParseLengthUnit(std::string_view text) {
  if (text == "m") return LengthUnit::kMetre;
  if (text == "cm") return LengthUnit::kCentimetre;
  if (text == "mm") return LengthUnit::kMillimetre;
  return InvalidArgumentError("unknown length unit " + Quote(text) + " (m, cm or mm)");
}

double MetresPerUnit(LengthUnit unit) {
  switch (unit) {
    case LengthUnit::kMetre:
      return 1.0;
    case LengthUnit::kCentimetre:
      return 0.01;
    case LengthUnit::kMillimetre:
      return 0.001;
  }
  return 1.0;
}

StatusOr<ImportedScene> ImportObjFile(const std::string& obj_path,
                                      const ObjImportOptions& options) {
  RELIGHT_ASSIGN_OR_RETURN(std::string obj_text, ReadFile(obj_path));
  const std::filesystem::path dir = std::filesystem::path(obj_path).parent_path();
  const TextLoader load_mtl = [&dir](const std::string& name, std::string* path) {
    const std::filesystem::path p(name);
    *path = (p.is_absolute() || dir.empty() ? p : dir / p).string();
    return ReadFile(*path);
  };
  std::optional<std::pair<std::string, std::string>> groups;
  if (!options.groups_path.empty()) {
    RELIGHT_ASSIGN_OR_RETURN(std::string text, ReadFile(options.groups_path));
    groups.emplace(options.groups_path, std::move(text));
  } else if (options.find_groups_file) {
    const std::string path = std::filesystem::path(obj_path).replace_extension(".groups").string();
    std::error_code ec;
    if (std::filesystem::is_regular_file(path, ec)) {
      RELIGHT_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
      groups.emplace(path, std::move(text));
    }
  }
  return Importer(options, obj_path).Run(std::move(obj_text), load_mtl, groups);
}

StatusOr<ImportedScene> ImportObjText(const ObjTexts& texts, const ObjImportOptions& options) {
  const TextLoader load_mtl = [&texts](const std::string& name,
                                       std::string* path) -> StatusOr<std::string> {
    *path = name;
    auto it = texts.mtl.find(name);
    if (it == texts.mtl.end()) return NotFoundError("no MTL text named " + Quote(name));
    return it->second;
  };
  std::optional<std::pair<std::string, std::string>> groups;
  if (texts.groups) groups.emplace(texts.groups_name, *texts.groups);
  return Importer(options, texts.obj_name).Run(texts.obj, load_mtl, groups);
}

}  // namespace relight::client
