#include "tests/fuzz/fuzz_support.h"

#include <google/protobuf/stubs/logging.h>

#include <cstdio>
#include <cstdlib>

#include "server/engine/mesher.h"

namespace relight::fuzz {

service::UploadLimits FuzzLimits() {
  service::UploadLimits l;
  l.scene.max_vertices = 4096;
  l.scene.max_faces = 4096;
  l.scene.max_surfaces = 256;
  l.scene.max_patches = 4096;
  l.max_upload_bytes = 1 << 20;
  return l;
}

std::vector<v1::UploadSceneRequest> BoxUpload(float max_edge_m) {
  struct S {
    const char* name;
    float rho[3], e[3];
    const char* group;
  };
  const S surfaces[] = {{"floor", {0.7f, 0.7f, 0.7f}, {0, 0, 0}, ""},
                        {"ceiling", {0.6f, 0.6f, 0.6f}, {5, 5, 5}, "ceiling"},
                        {"back", {0.5f, 0.5f, 0.5f}, {0, 0, 0}, ""},
                        {"front", {0.5f, 0.5f, 0.5f}, {1, 0.5f, 0.2f}, "front"},
                        {"left", {0.6f, 0.1f, 0.1f}, {0, 0, 0}, ""},
                        {"right", {0.1f, 0.6f, 0.1f}, {0, 0, 0}, ""}};
  std::vector<v1::UploadSceneRequest> out(2);
  v1::SceneHeader* h = out[0].mutable_header();
  h->set_name("box");
  h->mutable_meshing()->set_max_edge_m(max_edge_m);
  for (const S& s : surfaces) {
    v1::Surface* p = h->add_surfaces();
    p->set_name(s.name);
    p->mutable_reflectance()->set_r(s.rho[0]);
    p->mutable_reflectance()->set_g(s.rho[1]);
    p->mutable_reflectance()->set_b(s.rho[2]);
    p->mutable_emission()->set_r(s.e[0]);
    p->mutable_emission()->set_g(s.e[1]);
    p->mutable_emission()->set_b(s.e[2]);
    p->set_emitter_group(s.group);
  }
  v1::SceneChunk* c = out[1].mutable_chunk();
  c->set_sequence(0);
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < 2; ++x) {
        c->add_vertices(float(x));
        c->add_vertices(float(y));
        c->add_vertices(float(z));
      }
  auto v = [](int x, int y, int z) { return static_cast<uint32_t>(x + 2 * y + 4 * z); };
  const uint32_t faces[6][5] = {
      {0, v(0, 0, 0), v(0, 0, 1), v(1, 0, 1), v(1, 0, 0)},
      {1, v(0, 1, 0), v(1, 1, 0), v(1, 1, 1), v(0, 1, 1)},
      {2, v(0, 0, 1), v(0, 1, 1), v(1, 1, 1), v(1, 0, 1)},
      {3, v(0, 0, 0), v(1, 0, 0), v(1, 1, 0), v(0, 1, 0)},
      {4, v(0, 0, 0), v(0, 1, 0), v(0, 1, 1), v(0, 0, 1)},
      {5, v(1, 0, 0), v(1, 0, 1), v(1, 1, 1), v(1, 1, 0)},
  };
  for (const auto& f : faces) c->mutable_faces()->Add(f, f + 5);
  h->set_num_vertices(8);
  h->set_num_faces(6);
  h->set_total_bytes(4 * static_cast<uint64_t>(c->vertices_size() + c->faces_size()));
  return out;
}

std::string FrameRecords(const std::vector<std::string>& records) {
  std::string out;
  for (const std::string& r : records) {
    const std::size_t n = r.size() < 0xFFFF ? r.size() : 0xFFFF;
    out += static_cast<char>(n & 0xFF);
    out += static_cast<char>(n >> 8);
    out.append(r, 0, n);
  }
  return out;
}

std::vector<std::string_view> SplitRecords(std::string_view in) {
  std::vector<std::string_view> out;
  while (in.size() >= 2) {
    const std::size_t n = static_cast<unsigned char>(in[0]) |
                          (static_cast<std::size_t>(static_cast<unsigned char>(in[1])) << 8);
    in.remove_prefix(2);
    const std::size_t take = n < in.size() ? n : in.size();
    out.push_back(in.substr(0, take));
    in.remove_prefix(take);
  }
  return out;
}

const service::ServedScene& FuzzServedScene() {
  static const service::ServedScene* scene = [] {
    service::UploadAssembler assembler(FuzzLimits());
    for (const v1::UploadSceneRequest& m : BoxUpload(0.5f)) {
      if (!assembler.OnMessage(m).ok()) Fail("box upload rejected");
    }
    StatusOr<service::UploadedScene> up = assembler.Finish();
    if (!up.ok()) Fail(up.status().ToString());
    StatusOr<engine::Mesh> mesh =
        engine::MeshScene(up->scene, up->mesh_options, FuzzLimits().scene);
    if (!mesh.ok()) Fail(mesh.status().ToString());
    auto* s = new service::ServedScene;
    s->id = "fuzz-box";
    s->mesh = std::move(*mesh);
    s->surfaces = up->scene.surfaces;
    service::DeriveEmitters(s);
    // Stand-ins for the group responses: right sizes, distinct values.
    for (std::size_t g = 0; g < s->group_names.size(); ++g) {
      s->group_responses.emplace_back(3 * static_cast<std::size_t>(s->num_patches()),
                                      0.5f + float(g));
      s->group_incident.emplace_back(3 * static_cast<std::size_t>(s->num_patches()),
                                     1.5f + float(g));
    }
    return s;
  }();
  return *scene;
}

void QuietProtobuf() {
  google::protobuf::SetLogHandler(
      [](google::protobuf::LogLevel, const char*, int, const std::string&) {});
}

void Fail(const std::string& what) {
  std::fprintf(stderr, "fuzz invariant violated: %s\n", what.c_str());
  std::abort();
}

void CheckError(const Status& s, const char* where, StatusCode also_allowed) {
  if (s.ok()) return;
  if (s.code() != StatusCode::kInvalidArgument && s.code() != also_allowed) {
    Fail(std::string(where) + " returned an unexpected code: " + s.ToString());
  }
  if (s.message().empty()) Fail(std::string(where) + " returned an error without a message");
}

}  // namespace relight::fuzz
