#include "server/engine/scene_file.h"

#include <algorithm>
#include <charconv>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#ifndef RELIGHT_DATA_DIR
#error "RELIGHT_DATA_DIR must be defined by the build"
#endif

namespace relight::engine {
namespace {

std::vector<std::string_view> Tokens(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    std::size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

// strtod, not from_chars: libstdc++ 12 has floating from_chars, but strtod
// also accepts the "inf"/"nan" spellings so validation (not the parser) can
// reject them with the element named.
bool ParseDouble(std::string_view s, double& out) {
  const std::string str(s);
  char* end = nullptr;
  out = std::strtod(str.c_str(), &end);
  return end == str.c_str() + str.size() && !str.empty();
}

bool ParseInt(std::string_view s, int32_t& out) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

}  // namespace

StatusOr<Scene> ParseSceneText(std::string_view text) {
  Scene scene;
  std::map<std::string, int32_t, std::less<>> surface_index;
  bool header = false;
  int line_no = 0;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t nl = std::min(text.find('\n', pos), text.size());
    std::string_view line = text.substr(pos, nl - pos);
    pos = nl + 1;
    ++line_no;
    if (const std::size_t hash = line.find('#'); hash != std::string_view::npos) {
      line = line.substr(0, hash);
    }
    const std::vector<std::string_view> t = Tokens(line);
    if (t.empty()) continue;
    auto bad = [&](const std::string& why) {
      return InvalidArgumentError("line " + std::to_string(line_no) + ": " + why);
    };
    if (!header) {
      if (t.size() != 2 || t[0] != "relight-scene") {
        return bad("expected the header 'relight-scene 1'");
      }
      if (t[1] != "1") return bad("unsupported format version '" + std::string(t[1]) + "'");
      header = true;
      continue;
    }
    if (t[0] == "surface") {
      if (t.size() != 8 && t.size() != 9) {
        return bad("surface needs NAME, 3 reflectances, 3 emissions and an optional group");
      }
      Surface s;
      s.name = std::string(t[1]);
      for (int c = 0; c < 3; ++c) {
        double r = 0, e = 0;
        if (!ParseDouble(t[2 + c], r) || !ParseDouble(t[5 + c], e)) {
          return bad("surface '" + s.name + "': bad number");
        }
        s.reflectance[static_cast<std::size_t>(c)] = static_cast<float>(r);
        s.emission_w_m2[static_cast<std::size_t>(c)] = static_cast<float>(e);
      }
      if (t.size() == 9) s.emitter_group = std::string(t[8]);
      if (!surface_index.emplace(s.name, static_cast<int32_t>(scene.surfaces.size())).second) {
        return bad("surface '" + s.name + "' declared twice");
      }
      scene.surfaces.push_back(std::move(s));
    } else if (t[0] == "v") {
      Vec3 v;
      if (t.size() != 4 || !ParseDouble(t[1], v.x) || !ParseDouble(t[2], v.y) ||
          !ParseDouble(t[3], v.z)) {
        return bad("vertex needs three numbers");
      }
      scene.vertices_m.push_back(v);
    } else if (t[0] == "f") {
      if (t.size() != 5 && t.size() != 6) return bad("face needs a surface and 3 or 4 indices");
      const auto it = surface_index.find(t[1]);
      if (it == surface_index.end()) {
        return bad("face names undeclared surface '" + std::string(t[1]) + "'");
      }
      Face f;
      f.surface = it->second;
      f.num_vertices = static_cast<int32_t>(t.size() - 2);
      for (int k = 0; k < f.num_vertices; ++k) {
        if (!ParseInt(t[2 + static_cast<std::size_t>(k)], f.vertex[static_cast<std::size_t>(k)])) {
          return bad("bad vertex index '" + std::string(t[2 + static_cast<std::size_t>(k)]) + "'");
        }
      }
      scene.faces.push_back(f);
    } else {
      return bad("unknown record '" + std::string(t[0]) + "'");
    }
  }
  if (!header) return InvalidArgumentError("empty scene text (no 'relight-scene 1' header)");
  return scene;
}

StatusOr<Scene> LoadSceneFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError("cannot open scene file " + path);
  std::ostringstream buf;
  buf << in.rdbuf();
  StatusOr<Scene> scene = ParseSceneText(buf.str());
  if (!scene.ok()) return scene.status().WithContext(path);
  return scene;
}

std::string BuiltinDataDir() { return RELIGHT_DATA_DIR; }
std::string CornellBoxPath() { return BuiltinDataDir() + "/cornell_box.scene"; }

StatusOr<Scene> LoadCornellBox() {
  RELIGHT_ASSIGN_OR_RETURN(Scene scene, LoadSceneFile(CornellBoxPath()));
  RELIGHT_RETURN_IF_ERROR(ValidateScene(scene).WithContext(CornellBoxPath()));
  return scene;
}

}  // namespace relight::engine
