#include "client/scene_import.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

#include "server/engine/scene.h"

namespace relight::client {
namespace {

using ::testing::HasSubstr;

constexpr uint32_t kTri = SceneData::kTriangle;

std::string Data(const std::string& name) {
  return std::string(RELIGHT_CLIENT_TEST_DATA) + "/" + name;
}

// What the server would build from the upload (UploadAssembler's mapping),
// so the tests can check that imports pass the server's validation.
engine::Scene ToEngine(const SceneData& d) {
  engine::Scene s;
  for (std::size_t i = 0; i + 2 < d.vertices.size(); i += 3) {
    s.vertices_m.push_back({d.vertices[i], d.vertices[i + 1], d.vertices[i + 2]});
  }
  for (const v1::Surface& in : d.surfaces) {
    engine::Surface out;
    out.name = in.name();
    out.reflectance = {in.reflectance().r(), in.reflectance().g(), in.reflectance().b()};
    out.emission_w_m2 = {in.emission().r(), in.emission().g(), in.emission().b()};
    out.emitter_group = in.emitter_group();
    s.surfaces.push_back(out);
  }
  for (std::size_t i = 0; i + 4 < d.faces.size(); i += 5) {
    engine::Face f;
    f.surface = static_cast<int32_t>(d.faces[i]);
    f.num_vertices = d.faces[i + 4] == kTri ? 3 : 4;
    for (int k = 0; k < f.num_vertices; ++k) f.vertex[k] = static_cast<int32_t>(d.faces[i + 1 + k]);
    s.faces.push_back(f);
  }
  return s;
}

std::vector<uint32_t> Face(const SceneData& d, std::size_t i) {
  return {d.faces.begin() + static_cast<std::ptrdiff_t>(5 * i),
          d.faces.begin() + static_cast<std::ptrdiff_t>(5 * i + 5)};
}

// A unit square (4 vertices) plus `faces`, with a one-material MTL.
ObjTexts Square(const std::string& faces,
                const std::string& mtl = "newmtl grey\nKd 0.5 0.5 0.5\n") {
  ObjTexts t;
  t.obj_name = "sq.obj";
  t.obj = "mtllib sq.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl grey\n" + faces;
  t.mtl["sq.mtl"] = mtl;
  return t;
}

// ---- The room fixture.

TEST(ObjImportTest, ImportsRoomWithEmittersAndGroupsFile) {
  const StatusOr<ImportedScene> r = ImportObjFile(Data("room.obj"));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const SceneData& d = r->scene;
  EXPECT_EQ(r->groups_file, Data("room.groups"));
  EXPECT_EQ(d.vertices.size(), 15u * 3);
  ASSERT_EQ(d.surfaces.size(), 4u);  // unused_white is dropped
  EXPECT_EQ(d.surfaces[0].name(), "white");
  EXPECT_EQ(d.surfaces[1].name(), "red");
  EXPECT_EQ(d.surfaces[2].name(), "ceiling_light");
  EXPECT_EQ(d.surfaces[3].name(), "desk_lamp");
  EXPECT_FLOAT_EQ(d.surfaces[1].reflectance().r(), 0.6f);
  EXPECT_FLOAT_EQ(d.surfaces[1].reflectance().g(), 0.1f);
  EXPECT_EQ(d.surfaces[0].emission().r(), 0.0f);
  EXPECT_EQ(d.surfaces[0].emitter_group(), "");
  EXPECT_EQ(d.surfaces[2].emitter_group(), "ceiling");  // NAME@GROUP
  EXPECT_FLOAT_EQ(d.surfaces[2].emission().r(), 20.0f);
  EXPECT_FLOAT_EQ(d.surfaces[2].emission().b(), 15.0f);
  EXPECT_EQ(d.surfaces[3].emitter_group(), "desk");  // room.groups
  EXPECT_FLOAT_EQ(d.surfaces[3].emission().b(), 4.0f);

  ASSERT_EQ(d.faces.size(), 9u * 5);
  EXPECT_EQ(Face(d, 0), (std::vector<uint32_t>{0, 0, 1, 2, 3}));     // floor quad
  EXPECT_EQ(Face(d, 2), (std::vector<uint32_t>{1, 0, 4, 5, 1}));     // red, v//n tokens
  EXPECT_EQ(Face(d, 5), (std::vector<uint32_t>{0, 1, 5, 6, kTri}));  // triangle
  EXPECT_EQ(Face(d, 6), (std::vector<uint32_t>{0, 1, 6, 2, kTri}));  // relative indices
  EXPECT_EQ(Face(d, 7), (std::vector<uint32_t>{2, 8, 9, 10, 11}));   // light quad
  EXPECT_EQ(Face(d, 8), (std::vector<uint32_t>{3, 12, 13, 14, kTri}));
  EXPECT_EQ(r->quads_split, 0);
  EXPECT_FLOAT_EQ(d.vertices[3 * 8 + 1], 2.999f);

  const Status valid = engine::ValidateScene(ToEngine(d));
  EXPECT_TRUE(valid.ok()) << valid.ToString();
}

TEST(ObjImportTest, GroupNamingGivesOneSurfacePerObject) {
  ObjImportOptions o;
  o.naming = SurfaceNaming::kGroup;
  const StatusOr<ImportedScene> r = ImportObjFile(Data("room.obj"), o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  std::vector<std::string> names;
  for (const v1::Surface& s : r->scene.surfaces) names.push_back(s.name());
  EXPECT_EQ(names,
            (std::vector<std::string>{"room", "left_wall", "walls", "ceiling_light", "desk_lamp"}));
  EXPECT_EQ(r->scene.surfaces[3].emitter_group(), "ceiling");
  EXPECT_EQ(r->scene.surfaces[4].emitter_group(), "desk");
  EXPECT_TRUE(engine::ValidateScene(ToEngine(r->scene)).ok());
}

TEST(ObjImportTest, GroupNamingSplitsGroupsWithSeveralMaterials) {
  ObjTexts t = Square("g tile\nf 1 2 3\nusemtl dark\nf 1 3 4\n",
                      "newmtl grey\nKd 0.5 0.5 0.5\nnewmtl dark\nKd 0.1 0.1 0.1\n");
  ObjImportOptions o;
  o.naming = SurfaceNaming::kGroup;
  const StatusOr<ImportedScene> r = ImportObjText(t, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->scene.surfaces.size(), 2u);
  EXPECT_EQ(r->scene.surfaces[0].name(), "tile/grey");
  EXPECT_EQ(r->scene.surfaces[1].name(), "tile/dark");
}

TEST(ObjImportTest, ExplicitGroupsFileOverridesDiscoveryAndCanBeOff) {
  ObjImportOptions off;
  off.find_groups_file = false;
  const StatusOr<ImportedScene> r = ImportObjFile(Data("room.obj"), off);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->groups_file, "");
  EXPECT_EQ(r->scene.surfaces[3].emitter_group(), "");

  ObjImportOptions missing;
  missing.groups_path = Data("nothere.groups");
  const StatusOr<ImportedScene> m = ImportObjFile(Data("room.obj"), missing);
  EXPECT_EQ(m.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(m.status().message(), HasSubstr("nothere.groups"));
}

// ---- Units, faces.

TEST(ObjImportTest, MillimetresAreScaledToMetres) {
  ObjTexts t = Square("f 1 2 3 4\n");
  t.obj =
      "mtllib sq.mtl\nv 0 0 0\nv 548.8 0 0\nv 548.8 559.2 0\nv 0 559.2 0\nusemtl grey\nf 1 2 3 4\n";
  ObjImportOptions o;
  ASSERT_TRUE(ParseLengthUnit("mm").ok());
  o.unit = *ParseLengthUnit("mm");
  const StatusOr<ImportedScene> r = ImportObjText(t, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FLOAT_EQ(r->scene.vertices[3], 0.5488f);
  EXPECT_FLOAT_EQ(r->scene.vertices[7], 0.5592f);

  o.unit = LengthUnit::kCentimetre;
  const StatusOr<ImportedScene> cm = ImportObjText(t, o);
  ASSERT_TRUE(cm.ok());
  EXPECT_FLOAT_EQ(cm->scene.vertices[3], 5.488f);
}

TEST(ObjImportTest, ParsesLengthUnits) {
  EXPECT_EQ(*ParseLengthUnit("m"), LengthUnit::kMetre);
  EXPECT_EQ(*ParseLengthUnit("cm"), LengthUnit::kCentimetre);
  EXPECT_EQ(MetresPerUnit(LengthUnit::kMillimetre), 0.001);
  EXPECT_EQ(ParseLengthUnit("inch").status().code(), StatusCode::kInvalidArgument);
}

TEST(ObjImportTest, PentagonIsFanTriangulated) {
  ObjTexts t;
  t.obj_name = "ngon.obj";
  t.obj =
      "mtllib n.mtl\nusemtl grey\n"
      "v 0 0 0\nv 2 0 0\nv 3 1 0\nv 1 2 0\nv -1 1 0\n"
      "f 1 2 3 4 5\n";
  t.mtl["n.mtl"] = "newmtl grey\nKd 0.5 0.5 0.5\n";
  const StatusOr<ImportedScene> r = ImportObjText(t);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->polygons_triangulated, 1);
  ASSERT_EQ(r->scene.faces.size(), 3u * 5);
  EXPECT_EQ(Face(r->scene, 0), (std::vector<uint32_t>{0, 0, 1, 2, kTri}));
  EXPECT_EQ(Face(r->scene, 1), (std::vector<uint32_t>{0, 0, 2, 3, kTri}));
  EXPECT_EQ(Face(r->scene, 2), (std::vector<uint32_t>{0, 0, 3, 4, kTri}));
  EXPECT_TRUE(engine::ValidateScene(ToEngine(r->scene)).ok());
}

TEST(ObjImportTest, CollinearPolygonVertexAddsNoDegenerateTriangle) {
  // A square with an extra vertex in the middle of its first edge.
  ObjTexts t = Square("f 1 5 2 3 4\n");
  t.obj.insert(t.obj.find("usemtl"), "v 0.5 0 0\n");
  const StatusOr<ImportedScene> r = ImportObjText(t);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->scene.faces.size(), 2u * 5);  // (1 5 2) is dropped
  EXPECT_TRUE(engine::ValidateScene(ToEngine(r->scene)).ok());
}

TEST(ObjImportTest, NonConvexPolygonIsAnError) {
  ObjTexts t;
  t.obj_name = "star.obj";
  // (0,0) (2,0) (1,1.5) (2,2) (0,2): reflex at (1,1.5), so the fan from
  // (0,0) folds over.
  t.obj = "mtllib s.mtl\nusemtl grey\nv 0 0 0\nv 1 1.5 0\nv 2 0 0\nv 2 2 0\nv 0 2 0\nf 1 3 2 4 5\n";
  t.mtl["s.mtl"] = "newmtl grey\nKd 0.5 0.5 0.5\n";
  const StatusOr<ImportedScene> r = ImportObjText(t);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("star.obj:8: face 1"));
  EXPECT_THAT(r.status().message(), HasSubstr("not convex"));
}

TEST(ObjImportTest, ConcaveQuadIsSplitThroughItsReflexVertex) {
  // (0,0) (1,0) (0.3,0.3) (0,1): reflex at its third corner, so only the
  // diagonal from the first corner to the third lies inside.
  ObjTexts t = Square("f 1 2 5 4\n");
  t.obj.insert(t.obj.find("usemtl"), "v 0.3 0.3 0\n");
  const StatusOr<ImportedScene> r = ImportObjText(t);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->quads_split, 1);
  ASSERT_EQ(r->scene.faces.size(), 2u * 5);
  EXPECT_EQ(Face(r->scene, 0), (std::vector<uint32_t>{0, 0, 1, 4, kTri}));
  EXPECT_EQ(Face(r->scene, 1), (std::vector<uint32_t>{0, 0, 4, 3, kTri}));
  EXPECT_TRUE(engine::ValidateScene(ToEngine(r->scene)).ok());
}

TEST(ObjImportTest, NonPlanarQuadIsSplitAlongTheShorterDiagonal) {
  ObjTexts t = Square("f 1 2 5 4\n");
  t.obj.insert(t.obj.find("usemtl"), "v 1.2 1 0.01\n");  // 1 cm off the plane
  const StatusOr<ImportedScene> r = ImportObjText(t);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->quads_split, 1);
  // Diagonal 1-5 (0-based 0-4) is longer than 2-4 (1-3): split on 1-3.
  EXPECT_EQ(Face(r->scene, 0), (std::vector<uint32_t>{0, 0, 1, 3, kTri}));
  EXPECT_EQ(Face(r->scene, 1), (std::vector<uint32_t>{0, 1, 4, 3, kTri}));
  EXPECT_TRUE(engine::ValidateScene(ToEngine(r->scene)).ok());
}

TEST(ObjImportTest, FacesWithoutMaterialUseTheirGroupName) {
  ObjTexts t;
  t.obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\ng plinth\nf 1 3 4\n";
  ObjImportOptions o;
  o.default_reflectance = {0.25f, 0.25f, 0.25f};
  const StatusOr<ImportedScene> r = ImportObjText(t, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->scene.surfaces.size(), 2u);
  EXPECT_EQ(r->scene.surfaces[0].name(), "default");
  EXPECT_EQ(r->scene.surfaces[1].name(), "plinth");
  EXPECT_FLOAT_EQ(r->scene.surfaces[1].reflectance().g(), 0.25f);
}

TEST(ObjImportTest, LineNumbersCountCrLfAndCr) {
  ObjTexts t;
  t.obj_name = "dos.obj";
  t.obj = "\xEF\xBB\xBFv 0 0 0\r\nv 1 0 0\r\nv 0 1 0\rf 1 2 3\r\nf 1 2 x\r\n";
  const StatusOr<ImportedScene> r = ImportObjText(t);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("dos.obj:5: face 2: \"x\""));
}

// ---- Broken fixtures: code, file and line.

void ExpectError(const StatusOr<ImportedScene>& r, StatusCode code, const std::string& where,
                 const std::string& what) {
  EXPECT_EQ(r.status().code(), code) << r.status().ToString();
  EXPECT_THAT(r.status().message(), HasSubstr(where));
  EXPECT_THAT(r.status().message(), HasSubstr(what));
}

TEST(ObjImportErrorsTest, MissingObjFile) {
  ExpectError(ImportObjFile(Data("nothere.obj")), StatusCode::kNotFound, "nothere.obj",
              "cannot read");
}

TEST(ObjImportErrorsTest, MissingMtlFile) {
  ExpectError(ImportObjFile(Data("missing_mtl.obj")), StatusCode::kNotFound,
              "missing_mtl.obj:2:", "nothere.mtl");
}

TEST(ObjImportErrorsTest, MaterialNotDefined) {
  ExpectError(ImportObjFile(Data("undefined_material.obj")), StatusCode::kInvalidArgument,
              "undefined_material.obj:8: usemtl \"blue\"", "room.mtl");
}

TEST(ObjImportErrorsTest, KdOutOfRange) {
  ExpectError(ImportObjFile(Data("kd_range.obj")), StatusCode::kInvalidArgument,
              "kd_range.mtl:6: material \"hot_pink\"", "Kd 1.2 0.5 0.5 is outside [0, 1)");
}

TEST(ObjImportErrorsTest, GarbageLine) {
  ExpectError(ImportObjFile(Data("garbage.obj")), StatusCode::kInvalidArgument,
              "garbage.obj:5:", "\"this\"");
}

TEST(ObjImportErrorsTest, FaceIndexOutOfRange) {
  ExpectError(ImportObjFile(Data("index_range.obj")), StatusCode::kInvalidArgument,
              "index_range.obj:7: face 2", "99 is out of range [1, 3]");
}

TEST(ObjImportErrorsTest, EmptyFile) {
  ExpectError(ImportObjFile(Data("empty.obj")), StatusCode::kInvalidArgument,
              "empty.obj:1:", "no faces");
}

TEST(ObjImportErrorsTest, NegativeEmission) {
  ExpectError(ImportObjText(Square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.5 0.5\nKe 1 -2 1\n")),
              StatusCode::kInvalidArgument, "sq.mtl:3: material \"grey\"", "Ke 1 -2 1");
}

TEST(ObjImportErrorsTest, ReflectanceThatRoundsToOneAsFloat) {
  ExpectError(ImportObjText(Square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.999999999 0.5\n")),
              StatusCode::kInvalidArgument, "sq.mtl:2:", "outside [0, 1)");
}

TEST(ObjImportErrorsTest, MalformedNumbers) {
  ExpectError(ImportObjText(Square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.5\n")),
              StatusCode::kInvalidArgument, "sq.mtl:2:", "Kd needs 3 numbers");
  ExpectError(ImportObjText(Square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.5 O.5\n")),
              StatusCode::kInvalidArgument, "sq.mtl:2:", "\"O.5\" is not a finite number");
  ObjTexts t = Square("f 1 2 3\n");
  t.obj.insert(t.obj.find("usemtl"), "v 1 nan 0\n");
  ExpectError(ImportObjText(t), StatusCode::kInvalidArgument, "sq.obj:6: vertex 5", "\"nan\"");
}

TEST(ObjImportErrorsTest, BadFaceStatements) {
  ExpectError(ImportObjText(Square("f 1 2\n")), StatusCode::kInvalidArgument, "sq.obj:7: face 1",
              "at least 3");
  ExpectError(ImportObjText(Square("f 1 0 3\n")), StatusCode::kInvalidArgument, "sq.obj:7: face 1",
              "\"0\"");
  ExpectError(ImportObjText(Square("f 1 2 -5\n")), StatusCode::kInvalidArgument, "sq.obj:7: face 1",
              "-5 reaches before the first vertex");
  ExpectError(ImportObjText(Square("f 1 2/ 3\n")), StatusCode::kInvalidArgument,
              "sq.obj:7:", "\"2/\"");
  ExpectError(ImportObjText(Square("l 1 0\nf 1 2 3\n")), StatusCode::kInvalidArgument,
              "sq.obj:7: line", "\"0\"");
}

TEST(ObjImportErrorsTest, ForwardVertexReferenceIsAllowedWithinTheFile) {
  ObjTexts t = Square("f 1 2 5\nv 1 2 0\n");
  const StatusOr<ImportedScene> r = ImportObjText(t);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(Face(r->scene, 0), (std::vector<uint32_t>{0, 0, 1, 4, kTri}));
}

TEST(ObjImportErrorsTest, DuplicateMaterial) {
  ExpectError(ImportObjText(Square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.5 0.5\n\nnewmtl grey\n")),
              StatusCode::kInvalidArgument, "sq.mtl:4: material \"grey\"",
              "already defined at sq.mtl:1");
}

TEST(ObjImportErrorsTest, TwoMaterialsWithOneSurfaceName) {
  ObjTexts t = Square("", "newmtl grey@a\nKd 0.5 0.5 0.5\nnewmtl lamp@b\nnewmtl grey@b\n");
  t.obj =
      "mtllib sq.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl grey@a\nf 1 2 3\n"
      "usemtl grey@b\nf 1 3 4\n";
  ExpectError(ImportObjText(t), StatusCode::kInvalidArgument, "sq.obj:9: surface name \"grey\"",
              "material \"grey@a\"");
}

TEST(ObjImportErrorsTest, MaterialNameWithEmptyGroup) {
  ObjTexts t = Square("f 1 2 3\n", "newmtl grey@\n");
  t.obj.replace(t.obj.find("usemtl grey"), 11, "usemtl grey@");
  ExpectError(ImportObjText(t), StatusCode::kInvalidArgument, "sq.mtl:1:", "NAME@GROUP");
}

TEST(ObjImportErrorsTest, GroupsFileErrors) {
  ObjTexts t = Square("f 1 2 3\n", "newmtl grey\nKd 0.5 0.5 0.5\nnewmtl lamp@ceiling\n");
  t.groups_name = "sq.groups";
  t.groups = "# comment\ngrey walls\nlamp@ceiling desk\n";
  ExpectError(ImportObjText(t), StatusCode::kInvalidArgument,
              "sq.groups:3: material \"lamp@ceiling\"", "contradicts");
  t.groups = "blue walls\n";
  ExpectError(ImportObjText(t), StatusCode::kInvalidArgument, "sq.groups:1: material \"blue\"",
              "not defined in sq.mtl");
  t.groups = "grey\n";
  ExpectError(ImportObjText(t), StatusCode::kInvalidArgument, "sq.groups:1:", "MATERIAL GROUP");
  t.groups = "grey a\ngrey a\n";
  ExpectError(ImportObjText(t), StatusCode::kInvalidArgument, "sq.groups:2:", "already assigned");
  t.groups = "grey walls  # trailing comment\n";
  const StatusOr<ImportedScene> r = ImportObjText(t);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->scene.surfaces[0].emitter_group(), "walls");
  EXPECT_EQ(r->groups_file, "sq.groups");
}

TEST(ObjImportErrorsTest, NoMtllibForUsemtl) {
  ObjTexts t;
  t.obj_name = "bare.obj";
  t.obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl grey\nf 1 2 3\n";
  ExpectError(ImportObjText(t), StatusCode::kInvalidArgument, "bare.obj:4: usemtl \"grey\"",
              "no mtllib");
}

}  // namespace
}  // namespace relight::client
