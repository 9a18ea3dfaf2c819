#include "server/engine/scene_file.h"

#include <gtest/gtest.h>

#include <cmath>

#include "server/engine/content_hash.h"
#include "server/engine/embree_scene.h"
#include "server/engine/mesher.h"

namespace relight::engine {
namespace {

TEST(SceneFileTest, ParsesSurfacesVerticesFaces) {
  const StatusOr<Scene> s = ParseSceneText(
      "# a comment\n"
      "relight-scene 1\n"
      "surface wall 0.5 0.5 0.5 0 0 0\n"
      "surface lamp 0.1 0.2 0.3 4 5 6 circuit-a  # trailing comment\n"
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
      "f wall 0 1 2 3\n"
      "f lamp 0 1 2\n");
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_EQ(s->surfaces.size(), 2u);
  EXPECT_EQ(s->surfaces[1].emitter_group, "circuit-a");
  EXPECT_FLOAT_EQ(s->surfaces[1].emission_w_m2[2], 6.0f);
  ASSERT_EQ(s->faces.size(), 2u);
  EXPECT_EQ(s->faces[0].num_vertices, 4);
  EXPECT_EQ(s->faces[1].surface, 1);
  EXPECT_TRUE(ValidateScene(*s).ok());
}

TEST(SceneFileTest, ErrorsNameTheLine) {
  const char* bad[] = {
      "surface a 0 0 0 0 0 0\n",                                          // no header
      "relight-scene 2\n",                                                // version
      "relight-scene 1\nsurface a 0 0 0 0 0\n",                           // short surface
      "relight-scene 1\nv 1 2\n",                                         // short vertex
      "relight-scene 1\nv 1 2 x\n",                                       // bad number
      "relight-scene 1\nf nowhere 0 1 2\n",                               // undeclared surface
      "relight-scene 1\nsurface a 0 0 0 0 0 0\nf a 0 1 z\n",              // bad index
      "relight-scene 1\nsurface a 0 0 0 0 0 0\nsurface a 0 0 0 0 0 0\n",  // twice
      "relight-scene 1\nquad 0 1 2 3\n",                                  // unknown record
  };
  for (const char* text : bad) {
    const StatusOr<Scene> s = ParseSceneText(text);
    EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument) << text;
    EXPECT_NE(s.status().message().find("line"), std::string::npos) << s.status().ToString();
  }
}

TEST(SceneFileTest, MissingFileIsNotFound) {
  EXPECT_EQ(LoadSceneFile("/nonexistent/x.scene").status().code(), StatusCode::kNotFound);
}

TEST(SceneFileTest, CornellBoxLoadsAndValidates) {
  const StatusOr<Scene> s = LoadCornellBox();
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  double light_area = 0, total_area = 0;
  int light_faces = 0, red_triangles = 0;
  const Vec3 centre{0.278, 0.2744, 0.2796};
  for (const Face& f : s->faces) {
    Vec3 p[4];
    for (int k = 0; k < f.num_vertices; ++k)
      p[k] = s->vertices_m[static_cast<std::size_t>(f.vertex[static_cast<std::size_t>(k)])];
    const Vec3 n = NewellNormal(p, f.num_vertices);
    const Surface& surf = s->surfaces[static_cast<std::size_t>(f.surface)];
    total_area += 0.5 * Length(n);
    if (surf.name == "light") {
      ++light_faces;
      light_area += 0.5 * Length(n);
      EXPECT_LT(n.y, 0) << "the light faces down";
      EXPECT_NEAR(p[0].y, 0.5488 - 0.0005, 1e-12);
      EXPECT_EQ(surf.emitter_group, "ceiling_light");
      EXPECT_GT(surf.emission_w_m2[0], 0);
    }
    if (surf.name == "red_wall") {
      EXPECT_EQ(f.num_vertices, 3);
      ++red_triangles;
      EXPECT_GT(Dot(n, centre - p[0]), 0) << "walls face the room";
    }
    if (surf.name == "floor" || surf.name == "ceiling" || surf.name == "back_wall" ||
        surf.name == "green_wall") {
      EXPECT_GT(Dot(n, centre - p[0]), 0) << surf.name << " faces the room";
    }
  }
  EXPECT_EQ(light_faces, 1);
  EXPECT_EQ(red_triangles, 2);
  EXPECT_NEAR(light_area, 0.130 * 0.105, 1e-9);
  EXPECT_GT(total_area, 5 * 0.3);
}

TEST(SceneFileTest, PublishedRedWallQuadIsRejectedAsNonPlanar) {
  // The published quad (552.8 0 0, 549.6 0 559.2, 556 548.8 559.2, 556 548.8
  // 0 mm) is 3.2 mm non-planar, which is why the data file splits it.
  const StatusOr<Scene> s = ParseSceneText(
      "relight-scene 1\nsurface red_wall 0.576 0.083 0.056 0 0 0\n"
      "v 0.5528 0 0\nv 0.5496 0 0.5592\nv 0.556 0.5488 0.5592\nv 0.556 0.5488 0\n"
      "f red_wall 0 1 2 3\n");
  ASSERT_TRUE(s.ok());
  const Status v = ValidateScene(*s);
  EXPECT_EQ(v.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(v.message().find("non-planar"), std::string::npos) << v.message();
  EXPECT_NE(v.message().find("red_wall"), std::string::npos) << v.message();
}

TEST(ContentHashTest, StableAndSensitive) {
  const StatusOr<Scene> s = LoadCornellBox();
  ASSERT_TRUE(s.ok());
  const MeshOptions mo{.target_patches = 1000};
  const FormFactorOptions fo;
  const std::string h = ContentHash(*s, mo, fo);
  EXPECT_EQ(h.size(), 32u);
  EXPECT_EQ(h.find_first_not_of("0123456789abcdef"), std::string::npos);
  EXPECT_EQ(ContentHash(*s, mo, fo), h);

  Scene moved = *s;
  moved.vertices_m[3].x = std::nextafter(moved.vertices_m[3].x, 1.0);
  EXPECT_NE(ContentHash(moved, mo, fo), h);
  Scene recoloured = *s;
  recoloured.surfaces[0].reflectance[1] = 0.5f;
  EXPECT_NE(ContentHash(recoloured, mo, fo), h);
  Scene renamed = *s;
  renamed.surfaces[5].emitter_group = "other";
  EXPECT_NE(ContentHash(renamed, mo, fo), h);
  EXPECT_NE(ContentHash(*s, {.target_patches = 1001}, fo), h);
  EXPECT_NE(ContentHash(*s, {.max_edge_m = 0.05}, fo), h);
  MeshOptions ungraded = mo;
  ungraded.grade_contacts = false;
  EXPECT_NE(ContentHash(*s, ungraded, fo), h);
  FormFactorOptions finer;
  finer.visibility_grid = fo.visibility_grid + 1;
  EXPECT_NE(ContentHash(*s, mo, finer), h);
  FormFactorOptions unrefined;
  unrefined.refine_partial = false;
  EXPECT_NE(ContentHash(*s, mo, unrefined), h);
  // Options that do not change G do not change the key.
  FormFactorOptions other_api;
  other_api.ray_api = RayApi::kSingle;
  other_api.num_threads = 1;
  EXPECT_EQ(ContentHash(*s, mo, other_api), h);
}

TEST(EmbreeSceneTest, DeviceErrorsBecomeStatuses) {
  StatusOr<EmbreeDevice> created = EmbreeDevice::Create();
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  // Moved: the callback's state must follow the owner.
  EmbreeDevice device = std::move(created).value();
  EXPECT_TRUE(device.TakeError().ok());
  RTCGeometry bad = rtcNewGeometry(device.get(), static_cast<RTCGeometryType>(12345));
  EXPECT_EQ(bad, nullptr);
  const Status s = device.TakeError();
  EXPECT_EQ(s.code(), StatusCode::kInternal);
  EXPECT_NE(s.message().find("embree error"), std::string::npos) << s.ToString();
  EXPECT_TRUE(device.TakeError().ok()) << "the record is cleared";
}

TEST(EmbreeSceneTest, BuildsCornellBox) {
  const StatusOr<Scene> s = LoadCornellBox();
  ASSERT_TRUE(s.ok());
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok());
  StatusOr<EmbreeScene> scene = EmbreeScene::Build(*device, *s);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  // A ray from the floor straight up through the short block is occluded;
  // one beside the blocks reaches the ceiling.
  auto occluded = [&](float x, float z) {
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    RTCRay r{};
    r.org_x = x;
    r.org_y = 0.001f;
    r.org_z = z;
    r.dir_y = 1.0f;
    r.tnear = 0;
    r.tfar = 0.5f;
    r.mask = 0xffffffffu;
    rtcOccluded1(scene->get(), &ctx, &r);
    return r.tfar < 0;
  };
  EXPECT_TRUE(occluded(0.185f, 0.169f));
  EXPECT_FALSE(occluded(0.05f, 0.05f));
}

}  // namespace
}  // namespace relight::engine
