// Unit tests of the relight CLI's parts and of the client-side renderer:
// argument parsing, emission flags and files, result writers, patch
// assembly, camera conventions, shading and tone mapping, PNG output. The
// whole tool against a real relightd is cli_e2e_test.py.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>

#include "client/cli/args.h"
#include "client/cli/calculations.h"
#include "client/cli/emission.h"
#include "client/cli/luminaires.h"
#include "client/cli/results.h"
#include "client/cli/scene_source.h"
#include "client/render.h"
#include "tests/support/temp_dir.h"

namespace relight::cli {
namespace {

using relight::testing::TempDir;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// ---------------------------------------------------------------- args --

const std::vector<FlagSpec> kSpecs = {
    {"output", "OUT", "", 'o'}, {"group", "G", "", 0, true}, {"wait", "", ""}, {"width", "W", ""}};

TEST(ArgsTest, ParsesValuesAliasesRepeatsAndPositionals) {
  auto a = ParseArgs(
      {"scene", "--group", "a=1", "--group=b=2", "-o", "x.csv", "--wait", "--width=64"}, kSpecs);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(a->positional, std::vector<std::string>{"scene"});
  EXPECT_EQ(a->GetAll("group"), (std::vector<std::string>{"a=1", "b=2"}));
  EXPECT_EQ(a->Get("output"), "x.csv");
  EXPECT_TRUE(a->Has("wait"));
  EXPECT_EQ(*a->GetInt("width", 0, 1, 100), 64);
  EXPECT_EQ(a->GetInt("width", 0, 100, 200).status().code(), StatusCode::kInvalidArgument);
  auto dash = ParseArgs({"--", "--not-a-flag", "-"}, kSpecs);
  EXPECT_EQ(dash->positional, (std::vector<std::string>{"--not-a-flag", "-"}));
}

TEST(ArgsTest, UsageErrorsNameTheFlag) {
  auto unknown = ParseArgs({"--colour", "red"}, kSpecs);
  EXPECT_NE(unknown.status().message().find("--colour"), std::string::npos);
  auto missing = ParseArgs({"-o"}, kSpecs);
  EXPECT_NE(missing.status().message().find("--output needs a value"), std::string::npos);
  auto twice = ParseArgs({"-o", "a", "-o", "b"}, kSpecs);
  EXPECT_NE(twice.status().message().find("given twice"), std::string::npos);
  auto valued_bool = ParseArgs({"--wait=yes"}, kSpecs);
  EXPECT_NE(valued_bool.status().message().find("takes no value"), std::string::npos);
  auto a = ParseArgs({"--width", "12x"}, kSpecs);
  EXPECT_NE(a->GetInt("width", 0, 1, 100).status().message().find("--width=12x"),
            std::string::npos);
}

TEST(ArgsTest, NumbersAndFieldsFollowOneRule) {
  EXPECT_EQ(SplitCommas("a,,b,"), (std::vector<std::string>{"a", "", "b", ""}));
  EXPECT_EQ(Trim(" \t x y\r"), "x y");
  EXPECT_EQ(ParseFloat("0.25"), 0.25f);
  EXPECT_FALSE(ParseFloat("1e50"));  // out of float range
  EXPECT_FALSE(ParseFloat("1.5x"));
  EXPECT_FALSE(ParseFloat(""));
  EXPECT_FALSE(ParseDouble("nan"));
  EXPECT_EQ(ParseInteger("16777217"), 16777217L);
  EXPECT_FALSE(ParseInteger("3.0"));
}

// ------------------------------------------------------------ emission --

TEST(EmissionTest, GroupsScalesAndOwnEmission) {
  v1::RelightRequest r;
  ASSERT_TRUE(SetEmission({"lamp=0.5", "sign=1,0.5,0"}, "", 10, &r).ok());
  ASSERT_TRUE(r.has_groups());
  EXPECT_FLOAT_EQ(r.groups().scales().at("lamp").g(), 0.5f);
  EXPECT_FLOAT_EQ(r.groups().scales().at("sign").b(), 0.0f);
  v1::RelightRequest own;
  ASSERT_TRUE(SetEmission({}, "", 10, &own).ok());
  EXPECT_TRUE(own.has_own());
  v1::RelightRequest bad;
  EXPECT_NE(SetEmission({"lamp=-1"}, "", 10, &bad).message().find("--group lamp"),
            std::string::npos);
  EXPECT_NE(SetEmission({"lamp"}, "", 10, &bad).message().find("NAME=SCALE"), std::string::npos);
  EXPECT_NE(SetEmission({"a=1", "a=2"}, "", 10, &bad).message().find("twice"), std::string::npos);
  EXPECT_NE(SetEmission({"a=1"}, "e.csv", 10, &bad).message().find("cannot be combined"),
            std::string::npos);
  EXPECT_EQ(ParseRgb("1,2", "x").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseRgb("nan", "x").status().code(), StatusCode::kInvalidArgument);
}

TEST(EmissionTest, CircuitsAndGroupsShareOneNamespace) {
  v1::RelightRequest r;
  ASSERT_TRUE(
      SetEmission({{"ceiling=0.5"}, {"downlights=0.25", "desk=1,0.8,0.6"}, ""}, 10, &r).ok());
  ASSERT_TRUE(r.has_groups());
  EXPECT_EQ(r.groups().scales().size(), 3u);
  EXPECT_FLOAT_EQ(r.groups().scales().at("downlights").r(), 0.25f);
  EXPECT_FLOAT_EQ(r.groups().scales().at("desk").b(), 0.6f);
  EXPECT_TRUE(r.groups().luminaires().empty());
  v1::RelightRequest only;
  ASSERT_TRUE(SetEmission({{}, {"downlights=0"}, ""}, 10, &only).ok());
  EXPECT_TRUE(only.has_groups());

  v1::RelightRequest bad;
  const Status twice = SetEmission({{"a=1"}, {"a=2"}, ""}, 10, &bad);
  EXPECT_EQ(twice.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(twice.message().find("--circuit a given twice"), std::string::npos) << twice.message();
  EXPECT_NE(
      SetEmission({{}, {"a"}, ""}, 10, &bad).message().find("--circuit a: expected NAME=LEVEL"),
      std::string::npos);
  EXPECT_NE(SetEmission({{}, {"a=-1"}, ""}, 10, &bad).message().find("--circuit a"),
            std::string::npos);
  EXPECT_NE(SetEmission({{}, {"a=1"}, "e.csv"}, 10, &bad)
                .message()
                .find("--circuit and --emission cannot be combined"),
            std::string::npos);
}

TEST(EmissionTest, CsvFileSetsDenseEmissionAndErrorsNameTheLine) {
  TempDir dir;
  v1::RelightRequest r;
  const std::string good =
      dir.Write("e.csv", "patch,r,g,b\n# comment\n\n2, 1, 2, 3\n0,4,5,6  # trailing\n");
  ASSERT_TRUE(SetEmission({}, good, 3, &r).ok());
  ASSERT_TRUE(r.has_dense());
  EXPECT_EQ(std::vector<float>(r.dense().rgb().begin(), r.dense().rgb().end()),
            (std::vector<float>{4, 5, 6, 0, 0, 0, 1, 2, 3}));

  struct Case {
    std::string text, expect;
  };
  const std::vector<Case> cases = {
      {"0,1,1,1\n3,1,1,1\n", "bad.csv:2: patch 3 is not a patch index"},
      {"0,1,1,1\n0,2,2,2\n", "bad.csv:2: patch 0 already set on line 1"},
      {"1,1,-1,1\n", "bad.csv:1: patch 1: emission -1 must be non-negative"},
      {"0,1,1\n", "bad.csv:1: expected \"patch,r,g,b\""},
      {"0,1,1,1\nx,y,z,w\n", "bad.csv:2: expected"},
      {"1.5,1,1,1\n", "bad.csv:1: patch 1.5 is not a patch index"},
      {"0,1,1,x\n", "bad.csv:1: expected"},  // a typo on the first line is not taken for a header
      {"patch,r,g,b\n16777217,1,1,1\n", "bad.csv:2: patch 16777217 is not a patch index"},
  };
  for (const Case& c : cases) {
    const std::string path = dir.Write("bad.csv", c.text);
    v1::RelightRequest req;
    Status s = SetEmission({}, path, 3, &req);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << c.text;
    EXPECT_NE(s.message().find(c.expect), std::string::npos) << s.message();
  }
  v1::RelightRequest req;
  EXPECT_EQ(SetEmission({}, dir.File("absent.csv"), 3, &req).code(), StatusCode::kNotFound);
}

// ------------------------------------------------------------- patches --

// Two unit quads side by side in the plane z = 1, facing -z (towards an
// eye at the origin): patch 0 at x in [0, 1], patch 1 at x in [-1, 0].
client::Patches TwoQuads() {
  client::Patches p;
  p.num_patches = 2;
  p.surface_names = {"plus_x", "minus, x"};
  p.vertex_positions = {0,  -0.5f, 1, 0,  0.5f, 1, 1, 0.5f, 1, 1, -0.5f, 1,   // patch 0
                        -1, -0.5f, 1, -1, 0.5f, 1, 0, 0.5f, 1, 0, -0.5f, 1};  // patch 1
  p.patch_vertices = {0, 1, 2, 3, 4, 5, 6, 7};
  for (int i = 0; i < 2; ++i) {
    for (int k = 0; k < 4; ++k) {
      const std::size_t v =
          p.patch_vertices[4 * static_cast<std::size_t>(i) + static_cast<std::size_t>(k)];
      p.corners.insert(p.corners.end(),
                       p.vertex_positions.begin() + static_cast<std::ptrdiff_t>(3 * v),
                       p.vertex_positions.begin() + static_cast<std::ptrdiff_t>(3 * v + 3));
    }
    p.normals.insert(p.normals.end(), {0, 0, -1});
    p.areas_m2.push_back(1);
    p.surface_ids.push_back(static_cast<uint32_t>(i));
  }
  p.centroids = {0.5f, 0, 1, -0.5f, 0, 1};
  return p;
}

TEST(PatchesTest, AssembleChecksTheChunks) {
  const client::Patches want = TwoQuads();
  v1::PatchChunk a, b;
  a.set_first_patch(0);
  a.set_count(1);
  a.set_total_patches(2);
  b = a;
  b.set_first_patch(1);
  for (v1::PatchChunk* c : {&a, &b}) {
    const int i = static_cast<int>(c->first_patch());
    for (int k = 0; k < 12; ++k) c->add_corners(want.corners[static_cast<std::size_t>(12 * i + k)]);
    for (int k = 0; k < 3; ++k) c->add_normals(want.normals[static_cast<std::size_t>(3 * i + k)]);
    for (int k = 0; k < 3; ++k)
      c->add_centroids(want.centroids[static_cast<std::size_t>(3 * i + k)]);
    c->add_areas_m2(1);
    c->add_surface_ids(static_cast<uint32_t>(i));
  }
  for (float v : want.vertex_positions) a.add_vertex_positions(v);
  for (uint32_t v : want.patch_vertices) a.add_patch_vertices(v);
  for (const std::string& s : want.surface_names) a.add_surface_names(s);
  auto p = client::AssemblePatches({a, b});
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_EQ(p->num_patches, 2);
  EXPECT_EQ(p->corners, want.corners);
  EXPECT_EQ(p->surface_name(1), "minus, x");

  EXPECT_EQ(client::AssemblePatches({a}).status().code(),
            StatusCode::kDataLoss);  // a chunk missing
  EXPECT_EQ(client::AssemblePatches({b, a}).status().code(),
            StatusCode::kDataLoss);  // out of order
  v1::PatchChunk bad_vertex = a;
  bad_vertex.set_patch_vertices(3, 99);
  auto s = client::AssemblePatches({bad_vertex, b});
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(s.status().message().find("vertex 99"), std::string::npos);
}

// -------------------------------------------------------------- results --

TEST(ResultsTest, CsvJsonAndPlyCarryEveryPatch) {
  TempDir dir;
  const client::Patches p = TwoQuads();
  const std::vector<float> b = {1, 2, 3, 0.25f, 0.5f, 1e-7f};
  std::vector<float> vb(3 * 8);
  for (std::size_t i = 0; i < vb.size(); ++i) vb[i] = float(i);
  const std::vector<float> h = {10, 20, 30, 0, 0.5f, 0}, lux = {18.8f, 0.36f}, direct = {7, 0};
  Results r{"scene-1", &p, b, vb, 0, h, lux, direct};
  ASSERT_TRUE(WriteResults(dir.File("r.csv"), r).ok());
  // The columns up to b_b are the original contract; new ones are appended.
  EXPECT_EQ(ReadAll(dir.File("r.csv")),
            "patch,surface,area_m2,cx,cy,cz,nx,ny,nz,b_r,b_g,b_b,h_r,h_g,h_b,lux,lux_direct\n"
            "0,plus_x,1,0.5,0,1,0,0,-1,1,2,3,10,20,30,18.7999992,7\n"
            "1,\"minus, x\",1,-0.5,0,1,0,0,-1,0.25,0.5,1.00000001e-07,0,0.5,0,0.360000014,0\n");
  ASSERT_TRUE(WriteResults(dir.File("r.json"), r).ok());
  const std::string json = ReadAll(dir.File("r.json"));
  EXPECT_NE(json.find("\"scene_id\":\"scene-1\""), std::string::npos);
  EXPECT_NE(
      json.find("{\"index\":1,\"surface\":\"minus, x\",\"area_m2\":1,\"centroid\":[-0.5,0,1]"),
      std::string::npos);
  EXPECT_NE(json.find("\"radiosity\":[1,2,3],\"incident\":[10,20,30],\"lux\":18.7999992,"
                      "\"lux_direct\":7}"),
            std::string::npos);
  ASSERT_TRUE(WriteResults(dir.File("r.ply"), r).ok());
  const std::string ply = ReadAll(dir.File("r.ply"));
  const std::size_t body = ply.find("end_header\n") + 11;
  EXPECT_NE(ply.find("element vertex 8\n"), std::string::npos);
  EXPECT_NE(ply.find("element face 2\n"), std::string::npos);
  // 8 vertices of (3 floats, 3 bytes, 3 floats), 2 quads of (1 + 4 x 4 bytes).
  EXPECT_EQ(ply.size() - body, 8u * 27u + 2u * 17u);

  // PLY needs no illuminance; CSV and JSON do not write a column they lack.
  Results no_incident = r;
  no_incident.incident = {};
  EXPECT_TRUE(WriteResults(dir.File("n.ply"), no_incident).ok());
  EXPECT_EQ(WriteResults(dir.File("n.csv"), no_incident).code(), StatusCode::kInternal);
  EXPECT_FALSE(std::filesystem::exists(dir.File("n.csv")));

  EXPECT_EQ(ResultFormatOf("x.txt").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(WriteResults(dir.File("no/such/dir/r.csv"), r).code(), StatusCode::kUnavailable);
  EXPECT_FALSE(std::filesystem::exists(dir.File("r.csv.tmp")));
}

// ----------------------------------------------------------- luminaires --

v1::LayoutStatus TwoLuminaires() {
  v1::LayoutStatus s;
  s.set_version(3);
  s.set_recomputed(2);
  s.set_reused(46);
  s.set_direct_s(0.0401);
  s.set_solve_s(0.0203);
  v1::LuminaireStatus* a = s.add_luminaires();
  a->mutable_luminaire()->set_name("d1");
  a->mutable_luminaire()->set_circuit("downlights");
  a->mutable_luminaire()->mutable_photometry()->set_file_name("ies/down.ies");
  a->mutable_luminaire()->mutable_position_m()->set_x(1.5);
  a->mutable_luminaire()->mutable_position_m()->set_z(2.8);
  a->mutable_luminaire()->set_multiplier(0.5);
  a->set_format("IES LM-63-2002");
  a->set_flux_lm(1000.04);
  a->set_direct_flux_lm(998);
  v1::LuminaireStatus* b = s.add_luminaires();
  b->mutable_luminaire()->set_name("wall washer");
  b->mutable_luminaire()->mutable_photometry()->set_isotropic_lm(1200);
  b->mutable_luminaire()->mutable_aim()->set_x(1);
  b->mutable_luminaire()->set_spin_deg(90);
  b->mutable_luminaire()->mutable_color()->set_r(1);
  b->mutable_luminaire()->mutable_color()->set_g(0.5f);
  b->set_format("isotropic");
  b->set_flux_lm(1200);
  b->set_direct_flux_lm(600);
  return s;
}

// Regression: an aim of -up for y up, (-0, -1, -0), was listed as "-0,-1,-0".
TEST(LuminairesTest, TableShowsNegativeZeroAsZero) {
  v1::LayoutStatus s;
  v1::Luminaire* l = s.add_luminaires()->mutable_luminaire();
  l->set_name("down");
  l->mutable_aim()->set_x(-0.0);
  l->mutable_aim()->set_y(-1);
  l->mutable_aim()->set_z(-0.0);
  l->mutable_position_m()->set_y(-0.0);
  const std::string table = LayoutTable(s);
  EXPECT_NE(table.find(" 0,-1,0 "), std::string::npos) << table;
  EXPECT_EQ(table.find("-0,"), std::string::npos) << table;
}

TEST(LuminairesTest, UpdateLineSaysVersionCountsAndTimes) {
  v1::LayoutStatus s = TwoLuminaires();
  EXPECT_EQ(LayoutUpdateLine(s, 85.24),
            "layout v3: 2 luminaires (2 recomputed, 46 reused) in 85.2 ms (server: direct 40.1 ms, "
            "solves 20.3 ms)");
}

TEST(LuminairesTest, TableIsAlignedShowsDefaultsAndEndsWithTheTotal) {
  const std::string table = LayoutTable(TwoLuminaires());
  EXPECT_EQ(table,
            "NAME         CIRCUIT      PHOTOMETRY      FORMAT          POSITION_M  AIM     "
            "SPIN_DEG  MULT  COLOR    FLUX_LM  DIRECT_LM\n"
            "d1           downlights   ies/down.ies    IES LM-63-2002  1.5,0,2.8   0,0,-1         "
            "0   0.5  1,1,1     1000.0      998.0\n"
            "wall washer  wall washer  isotropic:1200  isotropic       0,0,0       1,0,0         "
            "90     1  1,0.5,0   1200.0      600.0\n"
            "layout v3: 2 luminaires, total flux 2200.0 lm\n");
  EXPECT_EQ(LayoutTable(v1::LayoutStatus()),
            "NAME  CIRCUIT  PHOTOMETRY  FORMAT  POSITION_M  AIM  SPIN_DEG  MULT  COLOR  FLUX_LM  "
            "DIRECT_LM\n"
            "layout v0: 0 luminaires, total flux 0.0 lm\n");
}

// --------------------------------------------------------- calculations --

TEST(CalculationsTest, StatsLineIsFixedFormat) {
  v1::IlluminanceStats s;
  s.set_em(512.34567);
  s.set_emin(301);
  s.set_emax(640.0000001);
  s.set_u0(301 / 512.34567);
  EXPECT_EQ(StatsLine(s), "Em=512.346 Emin=301 Emax=640 U0=0.587494");
  EXPECT_EQ(StatsLine(v1::IlluminanceStats()), "Em=0 Emin=0 Emax=0 U0=0");
}

v1::CalcResult TwoPointResult() {
  v1::CalcResult r;
  r.set_name("points-0123456789abcdef");
  for (float v : {27.5f, 10.0f}) r.add_lux(v);
  for (float v : {27.5f, 4.25f}) r.add_lux_direct(v);
  for (float v : {27.5f, 27.5f, 27.5f, 9.0f, 10.0f, 12.5f}) r.add_e(v);
  return r;
}

TEST(CalculationsTest, ResultsAreCheckedAgainstThePoints) {
  const v1::CalcResult r = TwoPointResult();
  EXPECT_TRUE(CheckCalcResult(r, "points-0123456789abcdef", 2, true).ok());
  EXPECT_EQ(CheckCalcResult(r, "desk", 2, true).code(), StatusCode::kDataLoss);
  const Status short_by_one = CheckCalcResult(r, "points-0123456789abcdef", 3, true);
  EXPECT_EQ(short_by_one.code(), StatusCode::kDataLoss);
  EXPECT_NE(short_by_one.message().find("for 3 points"), std::string::npos);
  // Without RGB asked for, the server sends none, and RGB would be a mismatch.
  EXPECT_EQ(CheckCalcResult(r, "points-0123456789abcdef", 2, false).code(), StatusCode::kDataLoss);
  v1::CalcResult y = r;
  y.clear_e();
  EXPECT_TRUE(CheckCalcResult(y, "points-0123456789abcdef", 2, false).ok());
  EXPECT_EQ(CheckCalcResult(y, "points-0123456789abcdef", 2, true).code(), StatusCode::kDataLoss);
}

TEST(CalculationsTest, CsvHasTheColumnsAndOneRowPerPoint) {
  TempDir dir;
  const std::string path = dir.path() + "/e.csv";
  const std::vector<double> xyz = {0.1, 2, -3.25, 1e-7, 0.3, 1.0 / 3};
  ASSERT_TRUE(WriteIlluminanceCsv(path, xyz, TwoPointResult()).ok());
  EXPECT_EQ(ReadAll(path),
            "x,y,z,e_direct,e_indirect,e,e_r,e_g,e_b\n"
            "0.1,2,-3.25,27.5,0,27.5,27.5,27.5,27.5\n"
            "1e-07,0.3,0.3333333333333333,4.25,5.75,10,9,10,12.5\n");
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  // lux_direct rounded above lux: e_indirect is 0, not -0.00001.
  v1::CalcResult r = TwoPointResult();
  r.set_lux_direct(0, 27.500002f);
  ASSERT_TRUE(WriteIlluminanceCsv(path, xyz, r).ok());
  EXPECT_NE(ReadAll(path).find("\n0.1,2,-3.25,27.500002,0,27.5,"), std::string::npos)
      << ReadAll(path);
  const Status unwritable = WriteIlluminanceCsv(dir.path() + "/no/such/e.csv", xyz, r);
  EXPECT_EQ(unwritable.code(), StatusCode::kUnavailable);
  EXPECT_NE(unwritable.message().find("no/such/e.csv"), std::string::npos);
}

TEST(CalculationsTest, AreaIsInTheSceneAxesOrder) {
  EXPECT_EQ(*ParseArea("0,1,4,5", v1::UP_Z), (std::vector<double>{0, 1, 4, 5}));
  EXPECT_EQ(*ParseArea("0, 1, 4, 5", v1::UP_X), (std::vector<double>{0, 1, 4, 5}));
  // Up y: the user gives x,z; the wire's plan coordinates are (z, x).
  EXPECT_EQ(*ParseArea("0,1,4,5", v1::UP_Y), (std::vector<double>{1, 0, 5, 4}));
  EXPECT_NE(ParseArea("0,1,4", v1::UP_Z).status().message().find("X0,Y0,X1,Y1"), std::string::npos);
  EXPECT_NE(ParseArea("0,1,a,5", v1::UP_Y).status().message().find("X0,Z0,X1,Z1"),
            std::string::npos);
  EXPECT_EQ(ParseArea("4,1,0,5", v1::UP_Z).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseArea("0,5,4,5", v1::UP_Z).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(*ParseWorkPlaneUp("y"), v1::UP_Y);
  EXPECT_EQ(*ParseWorkPlaneUp("+x"), v1::UP_X);
  EXPECT_EQ(*ParseWorkPlaneUp("z"), v1::UP_Z);
  EXPECT_NE(ParseWorkPlaneUp("-z").status().message().find("-z"), std::string::npos);
  EXPECT_FALSE(ParseWorkPlaneUp("up").ok());
}

v1::CalculationsStatus TwoObjects() {
  v1::CalculationsStatus s;
  v1::CalcObjectStatus* desk = s.add_objects();
  v1::CalcObject* o = desk->mutable_object();
  o->set_name("desk");
  o->set_spacing_m(0.25);
  v1::WorkPlane* w = o->mutable_workplane();
  w->set_height_m(0.8);
  w->set_up(v1::UP_Y);
  for (double v : {1.0, 0.0, 4.75, 5.0}) w->add_area(v);  // plan (z, x)
  desk->set_num_points(300);
  desk->set_area_m2(18.75);
  desk->set_nu(20);
  desk->set_nv(15);
  desk->set_spacing_m(0.25);
  desk->set_cell_u_m(0.25);
  desk->set_cell_v_m(0.25);
  desk->set_gather_s(0.8123);
  desk->set_direct_s(0.0514);
  desk->set_pairs(24000);
  desk->set_patches_seen(80);
  v1::CalcObjectStatus* pts = s.add_objects();
  pts->mutable_object()->set_name("points-0123456789abcdef");
  pts->mutable_object()->mutable_points();
  pts->set_num_points(12);
  return s;
}

TEST(CalculationsTest, GridAddLineSaysWhatTheServerDid) {
  EXPECT_EQ(*GridAddLine(TwoObjects(), "desk", 950.24),
            "grid desk: 300 points, 20 x 15 cells of 0.25 x 0.25 m (spacing 0.25 m, 18.75 m^2) "
            "in 950.2 ms (server: gather 0.812 s, direct 0.051 s, 24000 pairs, 80 patches seen)");
  EXPECT_EQ(GridAddLine(TwoObjects(), "hall", 1).status().code(), StatusCode::kNotFound);
}

TEST(CalculationsTest, TableHasOneLinePerObject) {
  EXPECT_EQ(CalculationsTable(TwoObjects()),
            "NAME                     KIND       POINTS  SPACING_M  AREA_M2  CELLS  PLACE\n"
            "desk                     workplane     300       0.25    18.75  20x15  "
            "y=0.8:0,1,5,4.75\n"
            "points-0123456789abcdef  points         12          -        -  -      -\n");
  EXPECT_EQ(CalculationsTable(v1::CalculationsStatus()),
            "NAME  KIND  POINTS  SPACING_M  AREA_M2  CELLS  PLACE\n");
}

// --------------------------------------------------------------- render --

client::Camera LookingAlongZ() {
  client::Camera c;
  c.eye = {0, 0, 0};
  c.target = {0, 0, 1};
  c.vertical_fov_deg = 90;
  return c;
}

const float* Pixel(const client::LinearImage& img, int x, int y) {
  return &img.rgb[3 * (static_cast<std::size_t>(y) * static_cast<std::size_t>(img.width) +
                       static_cast<std::size_t>(x))];
}

TEST(RenderTest, RadianceIsRadiosityOverPiAndPlusXIsOnTheLeft) {
  const client::Patches p = TwoQuads();
  const float pi = std::numbers::pi_v<float>;
  const std::vector<float> b = {pi, 0, 0, 0, 2 * pi, 0};  // +x red, -x green
  client::RenderOptions o;
  o.width = o.height = 64;
  o.smooth = false;
  auto img = client::Render(p, b, {}, LookingAlongZ(), o);
  ASSERT_TRUE(img.ok()) << img.status().ToString();
  // Looking along +z with +y up, +x is on the left (as the Cornell box's
  // red wall, at +x, is on the left of its published picture).
  EXPECT_NEAR(Pixel(*img, 16, 32)[0], 1.0f, 1e-5);
  EXPECT_NEAR(Pixel(*img, 48, 32)[1], 2.0f, 1e-5);
  EXPECT_EQ(Pixel(*img, 48, 32)[0], 0.0f);
  // The quads span y in [-0.5, 0.5] at distance 1: the top rows see nothing.
  EXPECT_EQ(img->hit[5 * 64 + 32], 0);
  EXPECT_EQ(Pixel(*img, 32, 5)[0], 0.0f);
  EXPECT_EQ(img->hit[32 * 64 + 16], 1);
}

TEST(RenderTest, BackFacesAreSeeThroughAndShadingIsSmooth) {
  client::Patches p = TwoQuads();
  std::vector<float> b(6, 1.0f);
  // Vertex radiosity rising with x over patch 0: 0 at x = 0, 2 pi at x = 1.
  std::vector<float> vb(3 * 8, 0.0f);
  for (int v : {2, 3}) vb[3 * static_cast<std::size_t>(v)] = 2 * std::numbers::pi_v<float>;
  client::RenderOptions o;
  o.width = o.height = 64;
  o.samples_per_axis = 1;
  auto img = client::Render(p, b, vb, LookingAlongZ(), o);
  ASSERT_TRUE(img.ok());
  // Pixel column 16's centre looks at x = 1 - 16.5 / 32 (tan 45 = 1), where
  // the radiance rises linearly from 0 at x = 0 to 2 at x = 1.
  EXPECT_NEAR(Pixel(*img, 16, 32)[0], (1.0f - 16.5f / 32) * 2, 1e-3f);
  EXPECT_LT(Pixel(*img, 28, 32)[0], Pixel(*img, 8, 32)[0]);  // darker towards x = 0
  // Turn patch 0 away from the eye: the ray passes through it.
  p.normals[2] = 1;
  img = client::Render(p, b, vb, LookingAlongZ(), o);
  EXPECT_EQ(img->hit[32 * 64 + 16], 0);
  EXPECT_EQ(img->hit[32 * 64 + 48], 1);
}

TEST(RenderTest, BadOptionsAreInvalidArgument) {
  const client::Patches p = TwoQuads();
  const std::vector<float> b(6, 1.0f);
  client::RenderOptions o;
  o.smooth = false;
  EXPECT_EQ(client::Render(p, std::vector<float>(5), {}, LookingAlongZ(), o).status().code(),
            StatusCode::kInvalidArgument);
  o.smooth = true;
  EXPECT_NE(
      client::Render(p, b, {}, LookingAlongZ(), o).status().message().find("vertex radiosity"),
      std::string::npos);
  o.smooth = false;
  o.width = 0;
  EXPECT_EQ(client::Render(p, b, {}, LookingAlongZ(), o).status().code(),
            StatusCode::kInvalidArgument);
  o.width = 8;
  client::Camera c = LookingAlongZ();
  c.up = {0, 0, 1};  // collinear with the view direction
  EXPECT_NE(client::Render(p, b, {}, c, o).status().message().find("collinear"), std::string::npos);
}

TEST(RenderTest, CamerasFrameTheScene) {
  const client::Camera cornell = client::CornellBoxCamera();
  EXPECT_FLOAT_EQ(cornell.eye.z, -0.8f);
  EXPECT_NEAR(cornell.vertical_fov_deg, 39.3f, 0.05f);
  const client::Patches p = TwoQuads();
  const client::Camera front = client::FramingCamera(p);
  EXPECT_NEAR(front.target.x, 0, 1e-6);
  EXPECT_NEAR(front.target.z, 1, 1e-6);
  EXPECT_LT(front.eye.z, 0);
  const std::vector<float> b(6, 1.0f);
  client::RenderOptions o;
  o.width = o.height = 32;
  o.smooth = false;
  auto img = client::Render(p, b, {}, front, o);
  ASSERT_TRUE(img.ok());
  int hits = 0;
  for (uint8_t h : img->hit) hits += h;
  EXPECT_GT(hits, 32 * 32 / 10);             // in view
  EXPECT_EQ(img->hit[0] + img->hit[31], 0);  // and with a margin
}

TEST(ToneMapTest, AutoExposureAndPng) {
  client::LinearImage img;
  img.width = 10;
  img.height = 10;
  img.rgb.assign(300, 0.0f);
  img.hit.assign(100, 1);
  for (int i = 0; i < 100; ++i) {
    for (int c = 0; c < 3; ++c) img.rgb[static_cast<std::size_t>(3 * i + c)] = 0.01f * float(i + 1);
  }
  const float e = client::AutoExposure(img);
  // The 95th percentile (luminance 0.95) maps to 0.7 before the sRGB curve.
  EXPECT_NEAR(1 - std::exp(-e * 0.95f), 0.7f, 0.01f);
  const std::vector<uint8_t> rgb = client::ToneMap(img, e);
  for (std::size_t i = 3; i < rgb.size(); ++i) EXPECT_GE(rgb[i], rgb[i - 3]);  // monotonic
  EXPECT_EQ(client::ToneMapChannel(0, e), 0);
  EXPECT_EQ(client::ToneMapChannel(1e9f, e), 255);
  EXPECT_EQ(client::AutoExposure(client::LinearImage{}), 1.0f);

  TempDir dir;
  ASSERT_TRUE(client::WritePng(dir.File("a.png"), 10, 10, rgb).ok());
  EXPECT_EQ(ReadAll(dir.File("a.png")).substr(1, 3), "PNG");
  EXPECT_EQ(client::WritePng(dir.File("b.png"), 10, 9, rgb).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(client::WritePng(dir.File("none/c.png"), 10, 10, rgb).code(), StatusCode::kNotFound);
}

// --------------------------------------------------------- scene source --

TEST(SceneSourceTest, BuiltinCornellBoxAndFormats) {
  auto box = LoadScene(kBuiltinCornellBox, {});
  ASSERT_TRUE(box.ok()) << box.status().ToString();
  EXPECT_EQ(box->default_name, "cornell_box");
  ASSERT_EQ(box->scene.surfaces.size(), 8u);
  EXPECT_EQ(box->scene.surfaces[5].emitter_group(), "ceiling_light");
  EXPECT_EQ(box->scene.faces.size() % 5, 0u);
  TempDir dir;
  const std::string tri = dir.Write("t.scene",
                                    "relight-scene 1\nsurface s 0.5 0.5 0.5 1 1 1 g\n"
                                    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf s 0 1 2\n");
  auto t = LoadScene(tri, {});
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  EXPECT_EQ(t->scene.faces, (std::vector<uint32_t>{0, 0, 1, 2, client::SceneData::kTriangle}));
  EXPECT_EQ(t->default_name, "t");
  EXPECT_EQ(LoadScene(dir.File("x.stl"), {}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(LoadScene(dir.File("x.scene"), {}).status().code(), StatusCode::kNotFound);
}

TEST(SceneSourceTest, UpAxisByFormat) {
  auto box = LoadScene(kBuiltinCornellBox, {});
  ASSERT_TRUE(box.ok()) << box.status().ToString();
  EXPECT_EQ(box->up, (Vec3{0, 1, 0})) << box->up.ToString();  // the published data are y up
  TempDir dir;
  dir.Write("t.mtl", "newmtl m\nKd 0.5 0.5 0.5\n");
  const std::string obj =
      dir.Write("t.obj", "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n");
  auto o = LoadScene(obj, {});
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->up, (Vec3{0, 1, 0})) << o->up.ToString();  // OBJ's convention
  const std::string scene = dir.Write("t.scene",
                                      "relight-scene 1\nsurface s 0.5 0.5 0.5 1 1 1 g\n"
                                      "v 0 0 0\nv 1 0 0\nv 0 1 0\nf s 0 1 2\n");
  auto t = LoadScene(scene, {});
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  EXPECT_EQ(t->up, (Vec3{0, 0, 1})) << t->up.ToString();  // the format states no axis
}

TEST(SceneSourceTest, ParseUpAxis) {
  const std::vector<std::pair<std::string, Vec3>> good = {
      {"x", {1, 0, 0}},   {"y", {0, 1, 0}},   {"z", {0, 0, 1}},  {"-x", {-1, 0, 0}},
      {"-y", {0, -1, 0}}, {"-z", {0, 0, -1}}, {"+z", {0, 0, 1}}, {"Y", {0, 1, 0}}};
  for (const auto& [text, want] : good) {
    auto up = ParseUpAxis(text);
    ASSERT_TRUE(up.ok()) << text << ": " << up.status().ToString();
    EXPECT_EQ(*up, want) << text;
  }
  for (const std::string bad : {"", "-", "xy", "0,0,1", "up", "--z"}) {
    auto up = ParseUpAxis(bad);
    EXPECT_EQ(up.status().code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(up.status().message().find("expected x, y, z"), std::string::npos) << bad;
  }
}

}  // namespace
}  // namespace relight::cli
