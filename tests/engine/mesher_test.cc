#include "server/engine/mesher.h"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/engine/test_scenes.h"

namespace relight::engine {
namespace {

using testing::SceneBuilder;

TEST(MesherTest, QuadToGridByEdgeLength) {
  SceneBuilder b;
  b.Surface("floor");
  b.Quad("floor", {0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {0, 1, 0});
  const StatusOr<Mesh> m = MeshScene(b.Build(), {.max_edge_m = 0.25});
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->num_patches(), 8 * 4);
  EXPECT_EQ(m->vertices_m.size(), 9u * 5u);  // shared grid vertices
  double area = 0;
  for (const Patch& p : m->patches) {
    area += p.area_m2;
    EXPECT_NEAR(p.area_m2, 0.0625, 1e-12);
    EXPECT_NEAR(p.normal.z, 1.0, 1e-12);
    EXPECT_EQ(p.num_corners, 4);
    for (const Vec3& c : p.corners_m) EXPECT_LE(std::abs(c.x - p.centroid_m.x), 0.125 + 1e-12);
  }
  EXPECT_NEAR(area, 2.0, 1e-12);
}

TEST(MesherTest, TriangleToSimilarTriangles) {
  SceneBuilder b;
  b.Surface("t");
  b.Triangle("t", {0, 0, 0}, {1, 0, 0}, {0, 1, 0});
  const StatusOr<Mesh> m = MeshScene(b.Build(), {.max_edge_m = 0.5});
  ASSERT_TRUE(m.ok());
  // Longest edge sqrt(2) -> k = 3 -> 9 triangles of area 0.5 / 9.
  ASSERT_EQ(m->num_patches(), 9);
  for (const Patch& p : m->patches) {
    EXPECT_NEAR(p.area_m2, 0.5 / 9, 1e-12);
    EXPECT_EQ(p.num_corners, 3);
    EXPECT_EQ(p.corners_m[3], p.corners_m[2]);
    EXPECT_NEAR(p.normal.z, 1.0, 1e-12);
  }
  EXPECT_EQ(m->vertices_m.size(), 10u);
}

TEST(MesherTest, TargetPatchCountIsReachedFromBelow) {
  const Scene cube = testing::UnitCubeInside();
  const StatusOr<Mesh> m = MeshScene(cube, {.target_patches = 600});
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->num_patches(), 600);  // 10 x 10 per face is reachable exactly
  const StatusOr<Mesh> m2 = MeshScene(cube, {.target_patches = 700});
  ASSERT_TRUE(m2.ok());
  EXPECT_LE(m2->num_patches(), 700);
  EXPECT_GE(m2->num_patches(), 600);
}

TEST(MesherTest, Deterministic) {
  const Scene cube = testing::UnitCubeInside();
  const StatusOr<Mesh> a = MeshScene(cube, {.target_patches = 500});
  const StatusOr<Mesh> b = MeshScene(cube, {.target_patches = 500});
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->num_patches(), b->num_patches());
  for (int i = 0; i < a->num_patches(); ++i) {
    const Patch& p = a->patches[static_cast<std::size_t>(i)];
    const Patch& q = b->patches[static_cast<std::size_t>(i)];
    EXPECT_EQ(p.corners_m, q.corners_m);
    EXPECT_EQ(p.area_m2, q.area_m2);
    EXPECT_EQ(p.vertex, q.vertex);
  }
}

TEST(MesherTest, VerticesAreNotSharedAcrossSurfaces) {
  const StatusOr<Mesh> m = MeshScene(testing::UnitCubeInside(), {.max_edge_m = 0.5});
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->vertices_m.size(), 6u * 9u);
  for (const Patch& p : m->patches) {
    for (int k = 0; k < 4; ++k) {
      EXPECT_EQ(m->vertex_surface[static_cast<std::size_t>(p.vertex[static_cast<std::size_t>(k)])],
                p.surface);
    }
  }
}

TEST(MesherTest, PatchToVertexAveragesByArea) {
  SceneBuilder b;
  b.Surface("floor");
  b.Quad("floor", {0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {0, 1, 0});
  const StatusOr<Mesh> m = MeshScene(b.Build(), {.max_edge_m = 1.0});
  ASSERT_TRUE(m.ok());
  ASSERT_EQ(m->num_patches(), 2);
  const std::vector<float> v = PatchToVertexValues(*m, std::vector<float>{1.0f, 3.0f}, 1);
  ASSERT_EQ(v.size(), 6u);
  int shared = 0;
  for (std::size_t k = 0; k < v.size(); ++k) {
    if (std::abs(m->vertices_m[k].x - 1.0) < 1e-12) {
      EXPECT_FLOAT_EQ(v[k], 2.0f);
      ++shared;
    }
  }
  EXPECT_EQ(shared, 2);
}

TEST(MesherTest, RejectsBadOptions) {
  const Scene cube = testing::UnitCubeInside();
  EXPECT_EQ(MeshScene(cube, {}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(MeshScene(cube, {.max_edge_m = 0.1, .target_patches = 10}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(MeshScene(cube, {.target_patches = 5}).status().code(), StatusCode::kInvalidArgument);
}

TEST(MesherTest, PatchLimit) {
  const Status s =
      MeshScene(testing::UnitCubeInside(), {.max_edge_m = 0.01}, {.max_patches = 1000}).status();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("60000 patches exceed the limit of 1000"), std::string::npos)
      << s.message();
}

}  // namespace
}  // namespace relight::engine
