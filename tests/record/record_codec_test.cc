// The record codec's scene half through a real store: what the pipeline
// writes is what the restart path rebuilds, and a scene half that storage
// reads intact but that does not parse is dropped, never retried.
#include "server/record/record_codec.h"

#include <gtest/gtest.h>

#include "storage/sqlite_scene_store.h"
#include "tests/storage/storage_test_util.h"

namespace relight::record {
namespace {

using storage::SqliteSceneStore;
using storage::testing::TempDir;

// A 1 m x 1 m floor below a 0.5 m x 0.5 m emitting panel facing it, with
// its options, as an upload stores it.
internal::StoredScene TwoPanelScene() {
  internal::StoredScene s;
  s.set_format_version(kStoredSceneVersion);
  s.set_name("two panels");
  s.mutable_meshing()->set_max_edge_m(0.25);
  s.mutable_quality()->set_visibility_grid(2);
  v1::Surface* floor = s.add_surfaces();
  floor->set_name("floor");
  floor->mutable_reflectance()->set_r(0.5f);
  floor->mutable_reflectance()->set_g(0.4f);
  floor->mutable_reflectance()->set_b(0.3f);
  v1::Surface* panel = s.add_surfaces();
  panel->set_name("panel");
  panel->mutable_reflectance()->set_g(0.1f);
  panel->mutable_emission()->set_r(10.f);
  panel->set_emitter_group("ceiling");
  for (float v :
       {0.f,  0.f,  0.f, 1.f,  0.f,  0.f, 1.f,  1.f,  0.f, 0.f,  1.f,  0.f,  // floor, z = 0
        .25f, .25f, 1.f, .25f, .75f, 1.f, .75f, .75f, 1.f, .75f, .25f, 1.f}) {
    s.add_vertices(v);
  }
  for (uint32_t v : {0u, 0u, 1u, 2u, 3u, 1u, 4u, 5u, 6u, 7u}) s.add_faces(v);
  return s;
}

TEST(RecordCodec, SceneHalfRoundTripsTheSceneItsOptionsAndTheMesh) {
  TempDir dir;
  auto store = SqliteSceneStore::Open(dir.File("cache.db"), {});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  const UploadLimits limits;
  auto scene = SceneFromStored(TwoPanelScene(), limits);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  auto mesh = engine::MeshScene(scene->scene, scene->mesh_options, limits.scene);
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  ASSERT_TRUE(PutScene(**store, "k1", *scene, *mesh).ok());

  auto got = GetScene(**store, "k1", limits);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->info.name, "two panels");
  EXPECT_EQ(got->scene.stored.SerializeAsString(), scene->stored.SerializeAsString());
  EXPECT_EQ(got->scene.mesh_options.max_edge_m, scene->mesh_options.max_edge_m);
  EXPECT_EQ(got->scene.form_factor_options.visibility_grid, 2);
  ASSERT_EQ(got->scene.scene.surfaces.size(), 2u);
  EXPECT_EQ(got->scene.scene.surfaces[1].emitter_group, "ceiling");
  EXPECT_EQ(got->scene.scene.surfaces[1].emission_w_m2[0], 10.f);
  ASSERT_EQ(got->mesh.num_patches(), mesh->num_patches());
  for (int i = 0; i < mesh->num_patches(); ++i) {
    const auto& a = mesh->patches[static_cast<std::size_t>(i)];
    const auto& b = got->mesh.patches[static_cast<std::size_t>(i)];
    EXPECT_EQ(a.surface, b.surface) << i;
    EXPECT_EQ(a.area_m2, b.area_m2) << i;
    EXPECT_EQ(a.vertex, b.vertex) << i;
  }
  EXPECT_EQ(got->mesh.vertex_surface, mesh->vertex_surface);
}

TEST(RecordCodec, SceneHalfThatDoesNotParseIsDroppedWithItsReason) {
  TempDir dir;
  auto store = SqliteSceneStore::Open(dir.File("cache.db"), {});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  const storage::StreamRef streams[] = {
      storage::StreamOf("scene", storage::StreamKind::kScene, "\xff\xff not a protobuf"),
      storage::StreamOf("patches", storage::StreamKind::kPatches, "")};
  ASSERT_TRUE((*store)->PutScene("k2", "broken", streams).ok());
  auto got = GetScene(**store, "k2", {});
  EXPECT_EQ(got.status().code(), StatusCode::kDataLoss) << got.status().ToString();
  EXPECT_EQ((*store)->Stat("k2").status().code(), StatusCode::kNotFound);
  auto log = (*store)->QuarantineLog();
  ASSERT_TRUE(log.ok());
  ASSERT_EQ(log->size(), 1u);
  EXPECT_NE((*log)[0].reason.find("does not parse"), std::string::npos) << (*log)[0].reason;
}

}  // namespace
}  // namespace relight::record
