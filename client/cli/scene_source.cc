#include "client/cli/scene_source.h"

#include <filesystem>
#include <string_view>

#include "server/engine/scene_file.h"

namespace relight::cli {

// Generated at build time from server/engine/data/cornell_box.scene.
extern const char kCornellBoxSceneText[];

namespace {

v1::Rgb WireRgb(const engine::Rgb& c) {
  v1::Rgb w;
  w.set_r(c[0]);
  w.set_g(c[1]);
  w.set_b(c[2]);
  return w;
}

}  // namespace

StatusOr<Vec3> ParseUpAxis(const std::string& text) {
  std::string_view t = text;
  double sign = 1;
  if (!t.empty() && (t.front() == '-' || t.front() == '+')) {
    sign = t.front() == '-' ? -1 : 1;
    t.remove_prefix(1);
  }
  if (t == "x" || t == "X") return Vec3{sign, 0, 0};
  if (t == "y" || t == "Y") return Vec3{0, sign, 0};
  if (t == "z" || t == "Z") return Vec3{0, 0, sign};
  return InvalidArgumentError("--up \"" + text + "\": expected x, y, z, -x, -y or -z");
}

client::SceneData ToSceneData(const engine::Scene& scene) {
  client::SceneData d;
  for (const engine::Surface& s : scene.surfaces) {
    v1::Surface w;
    w.set_name(s.name);
    *w.mutable_reflectance() = WireRgb(s.reflectance);
    *w.mutable_emission() = WireRgb(s.emission_w_m2);
    w.set_emitter_group(s.emitter_group);
    d.surfaces.push_back(std::move(w));
  }
  d.vertices.reserve(3 * scene.vertices_m.size());
  for (const Vec3& v : scene.vertices_m) {
    d.vertices.insert(d.vertices.end(),
                      {static_cast<float>(v.x), static_cast<float>(v.y), static_cast<float>(v.z)});
  }
  d.faces.reserve(5 * scene.faces.size());
  for (const engine::Face& f : scene.faces) {
    d.faces.push_back(static_cast<uint32_t>(f.surface));
    for (int k = 0; k < 4; ++k) {
      d.faces.push_back(k < f.num_vertices
                            ? static_cast<uint32_t>(f.vertex[static_cast<std::size_t>(k)])
                            : client::SceneData::kTriangle);
    }
  }
  return d;
}

StatusOr<client::SceneData> BuiltinCornellBox() {
  StatusOr<engine::Scene> scene = engine::ParseSceneText(kCornellBoxSceneText);
  if (!scene.ok()) return InternalError("built-in Cornell box: " + scene.status().message());
  return ToSceneData(*scene);
}

StatusOr<LoadedScene> LoadScene(const std::string& path, const client::ObjImportOptions& obj) {
  LoadedScene out;
  if (path == kBuiltinCornellBox) {
    RELIGHT_ASSIGN_OR_RETURN(out.scene, BuiltinCornellBox());
    out.default_name = "cornell_box";
    out.up = {0, 1, 0};
    return out;
  }
  const std::filesystem::path p(path);
  out.default_name = p.stem().string();
  std::string ext = p.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".obj") {
    RELIGHT_ASSIGN_OR_RETURN(client::ImportedScene imported, client::ImportObjFile(path, obj));
    out.scene = std::move(imported.scene);
    out.up = {0, 1, 0};
    if (!imported.groups_file.empty())
      out.notes.push_back("emitter groups from " + imported.groups_file);
    if (imported.quads_split > 0) {
      out.notes.push_back(std::to_string(imported.quads_split) +
                          " non-planar or non-convex quads split");
    }
    if (imported.polygons_triangulated > 0) {
      out.notes.push_back(std::to_string(imported.polygons_triangulated) +
                          " polygons triangulated");
    }
    for (std::string& w : imported.warnings) out.notes.push_back("warning: " + w);
    return out;
  }
  if (ext == ".scene") {
    RELIGHT_ASSIGN_OR_RETURN(engine::Scene scene, engine::LoadSceneFile(path));
    out.scene = ToSceneData(scene);
    return out;
  }
  return InvalidArgumentError(path + ": unknown scene format \"" + ext +
                              "\" (expected .obj with its .mtl, .scene, or " + kBuiltinCornellBox +
                              ")");
}

}  // namespace relight::cli
