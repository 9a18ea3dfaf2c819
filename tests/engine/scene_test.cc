// ValidateScene: one test per rule, each checking the code and that the
// message names the element and its surface.
#include "server/engine/scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "tests/engine/test_scenes.h"

namespace relight::engine {
namespace {

using testing::SceneBuilder;

Scene TwoSquares() {
  SceneBuilder b;
  b.Surface("floor", 0.5f);
  b.Surface("lamp", 0.5f, 10.0f, "group-a");
  b.Quad("floor", {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0});
  b.Quad("lamp", {0, 0, 1}, {0, 1, 1}, {1, 1, 1}, {1, 0, 1});
  return b.Build();
}

// Expects INVALID_ARGUMENT whose message contains every one of `parts`.
void ExpectInvalid(const Scene& scene, std::initializer_list<std::string> parts,
                   const SceneLimits& limits = {}) {
  const Status s = ValidateScene(scene, limits);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s.ToString();
  for (const std::string& p : parts)
    EXPECT_NE(s.message().find(p), std::string::npos) << p << " not in: " << s.message();
}

TEST(ValidateSceneTest, AcceptsValidScene) { EXPECT_TRUE(ValidateScene(TwoSquares()).ok()); }

TEST(ValidateSceneTest, NonFiniteVertex) {
  Scene s = TwoSquares();
  s.vertices_m[5].y = std::numeric_limits<double>::quiet_NaN();
  ExpectInvalid(s, {"vertex 5", "face 1", "surface 'lamp'", "non-finite"});
}

TEST(ValidateSceneTest, InfiniteVertex) {
  Scene s = TwoSquares();
  s.vertices_m[0].x = INFINITY;
  ExpectInvalid(s, {"vertex 0", "surface 'floor'", "inf"});
}

TEST(ValidateSceneTest, VertexIndexOutOfRange) {
  Scene s = TwoSquares();
  s.faces[1].vertex[2] = 99;
  ExpectInvalid(s, {"face 1", "surface 'lamp'", "vertex index 99 out of range"});
}

TEST(ValidateSceneTest, NegativeVertexIndex) {
  Scene s = TwoSquares();
  s.faces[0].vertex[0] = -1;
  ExpectInvalid(s, {"face 0", "surface 'floor'", "vertex index -1"});
}

TEST(ValidateSceneTest, BadVertexCount) {
  Scene s = TwoSquares();
  s.faces[0].num_vertices = 5;
  ExpectInvalid(s, {"face 0", "surface 'floor'", "5 vertices"});
}

TEST(ValidateSceneTest, SurfaceIndexOutOfRange) {
  Scene s = TwoSquares();
  s.faces[1].surface = 7;
  ExpectInvalid(s, {"face 1", "surface index 7", "no such surface"});
}

TEST(ValidateSceneTest, RepeatedVertex) {
  Scene s = TwoSquares();
  s.faces[0].vertex[2] = s.faces[0].vertex[0];
  ExpectInvalid(s, {"face 0", "surface 'floor'", "repeated"});
}

TEST(ValidateSceneTest, DegenerateFace) {
  SceneBuilder b;
  b.Surface("floor");
  b.Quad("floor", {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0});
  b.Triangle("floor", {0, 0, 1}, {0.5, 0, 1}, {1, 0, 1});  // collinear
  ExpectInvalid(b.Build(), {"face 1", "surface 'floor'", "degenerate", "area"});
}

TEST(ValidateSceneTest, NonPlanarQuad) {
  Scene s = TwoSquares();
  s.vertices_m[2].z = 0.01;  // 1 cm off on a 1.4 m diagonal
  ExpectInvalid(s, {"face 0", "surface 'floor'", "non-planar"});
}

TEST(ValidateSceneTest, SlightlyNonPlanarQuadWithinTolerance) {
  Scene s = TwoSquares();
  s.vertices_m[2].z = 1e-6;
  EXPECT_TRUE(ValidateScene(s).ok());
}

TEST(ValidateSceneTest, NonConvexQuad) {
  SceneBuilder b;
  b.Surface("floor");
  b.Quad("floor", {0, 0, 0}, {1, 0, 0}, {0.2, 0.2, 0}, {0, 1, 0});  // dart
  ExpectInvalid(b.Build(), {"face 0", "surface 'floor'", "not convex"});
}

TEST(ValidateSceneTest, ReflectanceOne) {
  Scene s = TwoSquares();
  s.surfaces[1].reflectance = {0.5f, 1.0f, 0.5f};
  ExpectInvalid(s, {"surface 1 'lamp'", "reflectance", "not in [0, 1)"});
}

TEST(ValidateSceneTest, NegativeReflectance) {
  Scene s = TwoSquares();
  s.surfaces[0].reflectance = {-0.1f, 0.5f, 0.5f};
  ExpectInvalid(s, {"surface 0 'floor'", "reflectance (-0.1"});
}

TEST(ValidateSceneTest, NanReflectance) {
  Scene s = TwoSquares();
  s.surfaces[0].reflectance[2] = std::numeric_limits<float>::quiet_NaN();
  ExpectInvalid(s, {"surface 0 'floor'", "reflectance", "nan"});
}

TEST(ValidateSceneTest, NegativeEmission) {
  Scene s = TwoSquares();
  s.surfaces[1].emission_w_m2 = {1.0f, -2.0f, 1.0f};
  ExpectInvalid(s, {"surface 1 'lamp'", "emission", "-2"});
}

TEST(ValidateSceneTest, InfiniteEmission) {
  Scene s = TwoSquares();
  s.surfaces[1].emission_w_m2[0] = INFINITY;
  ExpectInvalid(s, {"surface 1 'lamp'", "emission", "inf"});
}

TEST(ValidateSceneTest, EmptySurfaceName) {
  Scene s = TwoSquares();
  s.surfaces[0].name = "";
  ExpectInvalid(s, {"surface 0 ''", "empty name"});
}

TEST(ValidateSceneTest, DuplicateSurfaceName) {
  Scene s = TwoSquares();
  s.surfaces[1].name = "floor";
  ExpectInvalid(s, {"surface 1 'floor'", "duplicate name"});
}

TEST(ValidateSceneTest, NoFaces) {
  Scene s = TwoSquares();
  s.faces.clear();
  ExpectInvalid(s, {"no faces"});
}

TEST(ValidateSceneTest, TooManyVertices) {
  ExpectInvalid(TwoSquares(), {"8 vertices exceed the limit of 7"}, {.max_vertices = 7});
}

TEST(ValidateSceneTest, TooManyFaces) {
  ExpectInvalid(TwoSquares(), {"2 faces exceed the limit of 1"}, {.max_faces = 1});
}

TEST(ValidateSceneTest, TooManySurfaces) {
  ExpectInvalid(TwoSquares(), {"2 surfaces exceed the limit of 1"}, {.max_surfaces = 1});
}

TEST(ValidateSceneTest, ReportsEveryProblem) {
  Scene s = TwoSquares();
  s.surfaces[0].reflectance[0] = 2.0f;
  s.surfaces[1].emission_w_m2[1] = -1.0f;
  s.faces[1].vertex[0] = 42;
  s.vertices_m[1].x = NAN;
  ExpectInvalid(s, {"4 problem(s)", "surface 0 'floor': reflectance", "surface 1 'lamp': emission",
                    "face 1 of surface 'lamp': vertex index 42", "vertex 1"});
}

TEST(ValidateSceneTest, CapsTheMessageButCountsEverything) {
  Scene s = TwoSquares();
  for (int k = 0; k < 100; ++k) s.vertices_m.push_back({NAN, 0, 0});
  const Status st = ValidateScene(s);
  EXPECT_NE(st.message().find("100 problem(s)"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("and 36 more"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace relight::engine
