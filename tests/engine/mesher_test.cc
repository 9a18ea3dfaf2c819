#include "server/engine/mesher.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <utility>
#include <vector>

#include "server/engine/contact_lines.h"
#include "server/engine/scene_file.h"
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

// The same patches in the same order, bit for bit.
void ExpectSamePatches(const Mesh& a, const Mesh& b) {
  ASSERT_EQ(a.num_patches(), b.num_patches());
  for (int i = 0; i < a.num_patches(); ++i) {
    const Patch& p = a.patches[static_cast<std::size_t>(i)];
    const Patch& q = b.patches[static_cast<std::size_t>(i)];
    EXPECT_EQ(p.corners_m, q.corners_m);
    EXPECT_EQ(p.area_m2, q.area_m2);
    EXPECT_EQ(p.vertex, q.vertex);
  }
}

TEST(MesherTest, Deterministic) {
  const Scene cube = testing::UnitCubeInside();
  const StatusOr<Mesh> a = MeshScene(cube, {.target_patches = 500});
  const StatusOr<Mesh> b = MeshScene(cube, {.target_patches = 500});
  ASSERT_TRUE(a.ok() && b.ok());
  ExpectSamePatches(*a, *b);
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

// A 2 x 2 m floor (z = 0, facing up) with a wall along its edge x = 2 (a
// room corner, not a contact), and a 0.6 x 0.6 x 0.5 m box standing on it,
// turned 30 degrees against the floor's grid, lifted by `lift` m; sides and
// top only (no bottom). triangles: the box's sides as two triangles each.
Scene BoxOnFloor(double lift = 0, bool triangles = false) {
  SceneBuilder b;
  b.Surface("floor");
  b.Surface("wall");
  b.Surface("box");
  b.Quad("floor", {0, 0, 0}, {2, 0, 0}, {2, 2, 0}, {0, 2, 0});
  b.Quad("wall", {2, 0, 0}, {2, 0, 1}, {2, 2, 1}, {2, 2, 0});  // faces -x
  const double c = std::cos(std::numbers::pi / 6), s = std::sin(std::numbers::pi / 6);
  std::vector<Vec3> foot;
  const std::pair<double, double> local[] = {{-0.3, -0.3}, {0.3, -0.3}, {0.3, 0.3}, {-0.3, 0.3}};
  for (auto [u, v] : local) {
    foot.push_back({1 + c * u - s * v, 1 + s * u + c * v, lift});  // counter-clockwise
  }
  const Vec3 up{0, 0, 0.5};
  for (int k = 0; k < 4; ++k) {
    const Vec3 p = foot[static_cast<std::size_t>(k)],
               q = foot[static_cast<std::size_t>((k + 1) % 4)];
    if (triangles) {
      b.Triangle("box", p, q, q + up);
      b.Triangle("box", p, q + up, p + up);
    } else {
      b.Quad("box", p, q, q + up, p + up);  // faces outwards
    }
  }
  b.Quad("box", foot[0] + up, foot[1] + up, foot[2] + up, foot[3] + up);
  return b.Build();
}

std::vector<const Patch*> PatchesOfFace(const Mesh& m, int face) {
  std::vector<const Patch*> out;
  for (const Patch& p : m.patches) {
    if (p.face == face) out.push_back(&p);
  }
  return out;
}

// The patch of `face` whose polygon holds p (seen along its normal), or null.
const Patch* PatchAt(const Mesh& m, int face, Vec3 p) {
  for (const Patch* q : PatchesOfFace(m, face)) {
    bool inside = true;
    for (int k = 0; k < q->num_corners && inside; ++k) {
      const Vec3 a = q->corners_m[static_cast<std::size_t>(k)];
      const Vec3 b = q->corners_m[static_cast<std::size_t>((k + 1) % q->num_corners)];
      inside = Dot(Cross(b - a, p - a), q->normal) >= 0;
    }
    if (inside) return q;
  }
  return nullptr;
}

// Every patch of every face is planar in its face's plane, faces its way,
// and the face's patches cover its area; every corner is its vertex.
void ExpectFaithful(const Scene& scene, const Mesh& m) {
  for (std::size_t f = 0; f < scene.faces.size(); ++f) {
    const Face& face = scene.faces[f];
    std::vector<Vec3> v;
    for (int k = 0; k < face.num_vertices; ++k) {
      v.push_back(
          scene.vertices_m[static_cast<std::size_t>(face.vertex[static_cast<std::size_t>(k)])]);
    }
    const Vec3 n = NewellNormal(v, face.num_vertices);
    double area = 0;
    for (const Patch* p : PatchesOfFace(m, static_cast<int>(f))) {
      area += p->area_m2;
      EXPECT_GT(Dot(p->normal, Normalize(n)), 1 - 1e-12) << "face " << f;
      for (int k = 0; k < 4; ++k) {
        const Vec3 c = p->corners_m[static_cast<std::size_t>(k)];
        EXPECT_LT(std::abs(Dot(Normalize(n), c - v[0])), 1e-12) << "face " << f;
        const Vec3 vm =
            m.vertices_m[static_cast<std::size_t>(p->vertex[static_cast<std::size_t>(k)])];
        EXPECT_LT(Length(vm - c), 1e-8) << "face " << f;
      }
    }
    EXPECT_NEAR(area, 0.5 * Length(n), 1e-12) << "face " << f;
  }
}

TEST(MesherContactTest, FindsTheFootOfABoxAndNotTheRoomCorner) {
  const Scene scene = BoxOnFloor();
  const std::vector<ContactLine> lines = FindContactLines(scene, 1e-3);
  int on_floor = 0, on_sides = 0;
  for (const ContactLine& l : lines) {
    if (l.face == 0) {
      ++on_floor;
      EXPECT_EQ(l.edge, -1);
      EXPECT_TRUE(l.has_side);
      EXPECT_NEAR(Length(l.b_m - l.a_m), 0.6, 1e-9);
    } else {
      ASSERT_GE(l.face, 2);
      ASSERT_LE(l.face, 5) << "only the sides touch";
      ++on_sides;
      EXPECT_EQ(l.edge, 0);  // corners 0 -> 1: the bottom edge
    }
  }
  EXPECT_EQ(on_floor, 4);
  EXPECT_EQ(on_sides, 4);
}

TEST(MesherContactTest, PatchesNextToTheFootAreAQuarterOfTheNormalEdge) {
  const Scene scene = BoxOnFloor();
  const StatusOr<Mesh> graded = MeshScene(scene, {.max_edge_m = 0.25});
  const StatusOr<Mesh> uniform = MeshScene(scene, {.max_edge_m = 0.25, .grade_contacts = false});
  ASSERT_TRUE(graded.ok() && uniform.ok());
  EXPECT_GT(graded->num_patches(), uniform->num_patches());
  ExpectFaithful(scene, *graded);
  // The floor 1 cm outside the middle of each footprint edge: 1/16 of the
  // 0.25 m cell's area (edge 1/4); far from the box: the normal cell.
  const double c = std::cos(std::numbers::pi / 6), s = std::sin(std::numbers::pi / 6);
  for (int k = 0; k < 4; ++k) {
    const double a = k * std::numbers::pi / 2;
    const Vec3 out{c * std::cos(a) - s * std::sin(a), s * std::cos(a) + c * std::sin(a), 0};
    const Patch* p = PatchAt(*graded, 0, Vec3{1, 1, 0} + 0.31 * out);
    ASSERT_NE(p, nullptr);
    EXPECT_LE(p->area_m2, 0.0625 / 16 * (1 + 1e-9)) << "edge " << k;
  }
  const Patch* far = PatchAt(*graded, 0, {0.1, 1.9, 0});
  ASSERT_NE(far, nullptr);
  EXPECT_NEAR(far->area_m2, 0.0625, 1e-12);
  // The sides (0.6 wide, 0.5 high: 3 x 2 cells of 0.2 x 0.25 m): rows of
  // 1/4, 1/4, 1/2 of the normal height along the floor.
  for (int face = 2; face < 6; ++face) {
    for (const Patch* p : PatchesOfFace(*graded, face)) {
      const double zmin =
          std::min({p->corners_m[0].z, p->corners_m[1].z, p->corners_m[2].z, p->corners_m[3].z});
      const double expected = zmin < 0.1 ? 0.2 * 0.0625 : zmin < 0.2 ? 0.2 * 0.125 : 0.2 * 0.25;
      EXPECT_NEAR(p->area_m2, expected, 1e-9) << "face " << face << " z " << zmin;
    }
    EXPECT_EQ(PatchesOfFace(*graded, face).size(), 3u * 4u);
  }
}

TEST(MesherContactTest, FacesNotInContactAreUnchanged) {
  // The wall meets the floor at the floor's edge (a room corner) and the
  // box's top meets its sides at their edges: neither is a contact.
  const Scene scene = BoxOnFloor();
  const StatusOr<Mesh> graded = MeshScene(scene, {.max_edge_m = 0.25});
  const StatusOr<Mesh> uniform = MeshScene(scene, {.max_edge_m = 0.25, .grade_contacts = false});
  ASSERT_TRUE(graded.ok() && uniform.ok());
  for (int face : {1, 6}) {
    const std::vector<const Patch*> a = PatchesOfFace(*graded, face);
    const std::vector<const Patch*> b = PatchesOfFace(*uniform, face);
    ASSERT_EQ(a.size(), b.size()) << "face " << face;
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i]->corners_m, b[i]->corners_m) << "face " << face;
      EXPECT_EQ(a[i]->area_m2, b[i]->area_m2) << "face " << face;
    }
  }
  // A scene without contacts is meshed as without grading, bit for bit.
  const Scene cube = testing::UnitCubeInside();
  const StatusOr<Mesh> c1 = MeshScene(cube, {.target_patches = 600});
  const StatusOr<Mesh> c2 = MeshScene(cube, {.target_patches = 600, .grade_contacts = false});
  ASSERT_TRUE(c1.ok() && c2.ok());
  ASSERT_EQ(c1->num_patches(), c2->num_patches());
  for (int i = 0; i < c1->num_patches(); ++i) {
    EXPECT_EQ(c1->patches[static_cast<std::size_t>(i)].corners_m,
              c2->patches[static_cast<std::size_t>(i)].corners_m);
  }
}

TEST(MesherContactTest, NearlyTouchingIsAContactAndAGapIsNot) {
  // The scene's diagonal is 3 m: faces within 3 mm touch.
  const std::pair<double, bool> cases[] = {{0.001, true}, {0.02, false}};
  for (auto [lift, touches] : cases) {
    const Scene scene = BoxOnFloor(lift);
    const StatusOr<Mesh> graded = MeshScene(scene, {.max_edge_m = 0.25});
    const StatusOr<Mesh> uniform = MeshScene(scene, {.max_edge_m = 0.25, .grade_contacts = false});
    ASSERT_TRUE(graded.ok() && uniform.ok());
    EXPECT_EQ(graded->num_patches() > uniform->num_patches(), touches) << "lift " << lift;
  }
}

TEST(MesherContactTest, TargetCountsGradedPatchesAndIsDeterministic) {
  const Scene scene = BoxOnFloor();
  const StatusOr<Mesh> a = MeshScene(scene, {.target_patches = 400});
  const StatusOr<Mesh> b = MeshScene(scene, {.target_patches = 400});
  const StatusOr<Mesh> u = MeshScene(scene, {.target_patches = 400, .grade_contacts = false});
  ASSERT_TRUE(a.ok() && b.ok() && u.ok());
  EXPECT_LE(a->num_patches(), 400);
  EXPECT_GE(a->num_patches(), 280);
  EXPECT_LE(u->num_patches(), 400);
  ExpectSamePatches(*a, *b);
  EXPECT_EQ(a->vertices_m, b->vertices_m);
  // The floor's smallest patch is next to the foot, and far below its largest.
  double smallest = 1e9, largest = 0;
  for (const Patch* p : PatchesOfFace(*a, 0)) {
    smallest = std::min(smallest, p->area_m2);
    largest = std::max(largest, p->area_m2);
  }
  EXPECT_LE(smallest, largest / 15);
  // A target at the face count cannot be graded: one patch per face.
  const StatusOr<Mesh> one = MeshScene(scene, {.target_patches = 7});
  ASSERT_TRUE(one.ok()) << one.status().ToString();
  EXPECT_EQ(one->num_patches(), 7);
}

TEST(MesherContactTest, TriangleFacesAreRefinedTowardTheFoot) {
  const Scene scene = BoxOnFloor(0, /*triangles=*/true);
  const StatusOr<Mesh> graded = MeshScene(scene, {.max_edge_m = 0.25});
  const StatusOr<Mesh> uniform = MeshScene(scene, {.max_edge_m = 0.25, .grade_contacts = false});
  ASSERT_TRUE(graded.ok() && uniform.ok());
  ExpectFaithful(scene, *graded);
  // Triangle p, q, q + up (faces 2, 4, ...) has its edge p -> q on the
  // floor: the patches there are triangles of a quarter of the normal edge.
  for (int face = 2; face < 10; face += 2) {
    double lowest = 1e9, normal = 0;
    for (const Patch* p : PatchesOfFace(*graded, face)) {
      EXPECT_EQ(p->num_corners, 3);
      if (std::min({p->corners_m[0].z, p->corners_m[1].z, p->corners_m[2].z}) < 1e-12) {
        lowest = std::min(lowest, p->area_m2);
      }
    }
    for (const Patch* p : PatchesOfFace(*uniform, face)) normal = std::max(normal, p->area_m2);
    EXPECT_NEAR(lowest, normal / 16, 1e-9 * normal) << "face " << face;
  }
}

TEST(MesherContactTest, CornellBoxFloorIsGradedAtTheBlocksFeet) {
  // The case: 8000 patches, the blocks turned against the floor's
  // grid. Points 3 mm outside the middle of each footprint edge lie in
  // floor patches a quarter of the floor's normal edge (1/16 of its area;
  // asserted as below 1/12: the floor is not a parallelogram).
  const StatusOr<Scene> scene = LoadCornellBox();
  ASSERT_TRUE(scene.ok());
  const StatusOr<Mesh> m = MeshScene(*scene, {.target_patches = 8000});
  ASSERT_TRUE(m.ok());
  EXPECT_LE(m->num_patches(), 8000);
  EXPECT_GE(m->num_patches(), 7900);
  double normal = 0;
  for (const Patch* p : PatchesOfFace(*m, 0)) normal = std::max(normal, p->area_m2);
  const double feet[2][4][2] = {
      {{0.13, 0.065}, {0.29, 0.114}, {0.24, 0.272}, {0.082, 0.225}},    // short block
      {{0.423, 0.247}, {0.472, 0.406}, {0.314, 0.456}, {0.265, 0.296}}  // tall block
  };
  for (const auto& foot : feet) {
    const double cx = 0.25 * (foot[0][0] + foot[1][0] + foot[2][0] + foot[3][0]);
    const double cz = 0.25 * (foot[0][1] + foot[1][1] + foot[2][1] + foot[3][1]);
    for (int k = 0; k < 4; ++k) {
      const double mx = 0.5 * (foot[k][0] + foot[(k + 1) % 4][0]);
      const double mz = 0.5 * (foot[k][1] + foot[(k + 1) % 4][1]);
      const Vec3 out = Normalize(Vec3{mx - cx, 0, mz - cz});
      const Patch* p = PatchAt(*m, 0, Vec3{mx, 0, mz} + 0.003 * out);
      ASSERT_NE(p, nullptr);
      EXPECT_LE(p->area_m2, normal / 12) << "edge " << k << " at " << mx << ", " << mz;
    }
  }
}

// Smooth shading across contact grading's T-junctions: every vertex in the
// middle of a coarser patch's edge is found, and takes the mean of that
// edge's ends, so the values along the edge are the coarse patch's own
// interpolation (continuous) instead of the fine patches' average (a jump).
TEST(MesherContactTest, HangingVerticesInterpolateTheirCoarseEdge) {
  const StatusOr<Scene> scene = LoadCornellBox();
  ASSERT_TRUE(scene.ok());
  const StatusOr<Mesh> m = MeshScene(*scene, {.target_patches = 2000});
  ASSERT_TRUE(m.ok());
  ASSERT_FALSE(m->hanging.empty());
  for (const HangingVertex& h : m->hanging) {
    const Vec3 v = m->vertices_m[static_cast<std::size_t>(h.vertex)];
    const Vec3 a = m->vertices_m[static_cast<std::size_t>(h.a)];
    const Vec3 b = m->vertices_m[static_cast<std::size_t>(h.b)];
    EXPECT_LT(Length(v - 0.5 * (a + b)), 1e-9);
    EXPECT_EQ(m->vertex_surface[static_cast<std::size_t>(h.vertex)],
              m->vertex_surface[static_cast<std::size_t>(h.a)]);
  }
  // A field linear in x on the patches' centroids: at a hanging vertex the
  // result is the mean of its edge's ends, exactly as computed.
  std::vector<float> per_patch;
  for (const Patch& p : m->patches) per_patch.push_back(static_cast<float>(p.centroid_m.x));
  const std::vector<float> v = PatchToVertexValues(*m, per_patch, 1);
  for (const HangingVertex& h : m->hanging) {
    EXPECT_FLOAT_EQ(v[static_cast<std::size_t>(h.vertex)],
                    0.5f * (v[static_cast<std::size_t>(h.a)] + v[static_cast<std::size_t>(h.b)]));
  }
  // Without grading there are no T-junctions.
  const StatusOr<Mesh> uniform =
      MeshScene(*scene, {.target_patches = 2000, .grade_contacts = false});
  ASSERT_TRUE(uniform.ok());
  EXPECT_TRUE(uniform->hanging.empty());
}

}  // namespace
}  // namespace relight::engine
