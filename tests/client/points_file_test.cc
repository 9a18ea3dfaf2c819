// Unit tests of the calculation-point reader (client/points_file.h): a good
// file in any column order, normals normalized, and one test per malformed
// case, each checking the "FILE: line N: column COL:" form; and the
// content-addressed names of point sets.
#include "client/points_file.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>

#include "tests/support/temp_dir.h"

namespace relight::client {
namespace {

using relight::testing::TempDir;

StatusOr<v1::PointSet> Parse(const std::string& text) { return ParsePointsText(text, "pts.csv"); }

// The error's message, which must start "pts.csv: line LINE: column COLUMN: ".
std::string ErrorAt(const std::string& text, int line, const std::string& column) {
  StatusOr<v1::PointSet> p = Parse(text);
  EXPECT_FALSE(p.ok()) << text;
  if (p.ok()) return "";
  EXPECT_EQ(p.status().code(), StatusCode::kInvalidArgument);
  const std::string prefix = "pts.csv: line " + std::to_string(line) + ": column " + column + ": ";
  EXPECT_EQ(p.status().message().rfind(prefix, 0), 0u)
      << "got: " << p.status().message() << "\nwanted prefix: " << prefix;
  return p.status().message();
}

TEST(PointsFileTest, ReadsPointsInOrder) {
  auto p = Parse(
      "\xEF\xBB\xBFx,y,z,nx,ny,nz\r\n"
      "# a comment\n"
      "1, 2, 3, 0, 0, 1\r\n"
      "\n"
      "  -0.5,+4e-1,0.8,1,0,0\n"
      "0.25,0.125,2.75,0,-1,0");  // no final newline
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  ASSERT_EQ(p->positions_m_size(), 9);
  ASSERT_EQ(p->normals_size(), 9);
  EXPECT_EQ(p->positions_m(0), 1);
  EXPECT_EQ(p->positions_m(2), 3);
  EXPECT_EQ(p->positions_m(3), -0.5);
  EXPECT_EQ(p->positions_m(4), 0.4);
  EXPECT_EQ(p->positions_m(8), 2.75);
  EXPECT_EQ(p->normals(2), 1);
  EXPECT_EQ(p->normals(3), 1);
  EXPECT_EQ(p->normals(7), -1);
}

TEST(PointsFileTest, ColumnsInAnyOrderAndNormalsNormalized) {
  auto p = Parse("nz,ny,nx,z,y,x\n0.7071,0,0.7071,3,2,1\n");
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_EQ(p->positions_m(0), 1);
  EXPECT_EQ(p->positions_m(1), 2);
  EXPECT_EQ(p->positions_m(2), 3);
  const double n = std::hypot(p->normals(0), p->normals(1), p->normals(2));
  EXPECT_NEAR(n, 1, 1e-15);
  EXPECT_NEAR(p->normals(0), std::sqrt(0.5), 1e-15);
  EXPECT_NEAR(p->normals(2), std::sqrt(0.5), 1e-15);
}

TEST(PointsFileTest, HeaderErrors) {
  ErrorAt("", 1, "x");
  ErrorAt("# only a comment\n\n", 1, "x");
  EXPECT_NE(ErrorAt("x,y,z,nx,ny,nz,w\n", 1, "w").find("unknown column"), std::string::npos);
  EXPECT_NE(ErrorAt("x,y,z,nx,nx,nz\n", 1, "nx").find("repeated"), std::string::npos);
  EXPECT_NE(ErrorAt("x,y,nx,ny,nz\n", 1, "z").find("missing from the header"), std::string::npos);
  EXPECT_NE(ErrorAt("x,,y,z,nx,ny,nz\n", 1, "2").find("empty column name"), std::string::npos);
  // A data line where the header should be is an unknown column.
  ErrorAt("1,2,3,0,0,1\n", 1, "1");
}

TEST(PointsFileTest, NoPoints) {
  EXPECT_NE(ErrorAt("# points\nx,y,z,nx,ny,nz\n# nothing\n", 2, "x").find("no points"),
            std::string::npos);
}

TEST(PointsFileTest, FieldCountErrors) {
  EXPECT_NE(ErrorAt("x,y,z,nx,ny,nz\n1,2,3,0,0\n", 2, "nz").find("5 fields"), std::string::npos);
  EXPECT_NE(ErrorAt("x,y,z,nx,ny,nz\n1,2,3,0,0,1,9\n", 2, "7").find("7 fields"), std::string::npos);
}

TEST(PointsFileTest, NumberErrors) {
  const std::string h = "x,y,z,nx,ny,nz\n0,0,0,0,0,1\n";
  EXPECT_NE(ErrorAt(h + "1,,3,0,0,1\n", 3, "y").find("empty"), std::string::npos);
  EXPECT_NE(ErrorAt(h + "1,2,3m,0,0,1\n", 3, "z").find("\"3m\" is not a number"),
            std::string::npos);
  EXPECT_NE(ErrorAt(h + "1;2,3,4,0,0,1\n", 3, "x").find("is not a number"), std::string::npos);
  EXPECT_NE(ErrorAt(h + "1,2,3,nan,0,1\n", 3, "nx").find("not finite"), std::string::npos);
  EXPECT_NE(ErrorAt(h + "inf,2,3,0,0,1\n", 3, "x").find("not finite"), std::string::npos);
  EXPECT_NE(ErrorAt(h + "1,2,1e999,0,0,1\n", 3, "z").find("out of range"), std::string::npos);
  ErrorAt(h + "1,2,3,0,0,+\n", 3, "nz");
  // Columns out of order: the error names the header's column.
  EXPECT_NE(ErrorAt("nz,x,y,z,nx,ny\n1,a,2,3,0,0\n", 2, "x").find("\"a\""), std::string::npos);
}

TEST(PointsFileTest, NormalErrors) {
  const std::string h = "x,y,z,nx,ny,nz\n";
  EXPECT_NE(ErrorAt(h + "1,2,3,0,0,0\n", 2, "nx").find("the normal is zero"), std::string::npos);
  EXPECT_NE(ErrorAt(h + "1,2,3,0,0,10\n", 2, "nx").find("has length 10"), std::string::npos);
  EXPECT_NE(ErrorAt(h + "1,2,3,0.5,0,0.5\n", 2, "nx").find("expected a unit vector"),
            std::string::npos);
  EXPECT_TRUE(Parse(h + "1,2,3,0,0,1.009\n").ok());  // within 1%
}

TEST(PointsFileTest, ReadsFilesAndNamesMissingOnes) {
  TempDir dir;
  const std::string path = dir.path() + "/p.csv";
  std::ofstream(path) << "x,y,z,nx,ny,nz\n1,2,3,0,0,1\n";
  auto p = ReadPointsFile(path);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_EQ(p->positions_m_size(), 3);
  auto missing = ReadPointsFile(dir.path() + "/absent.csv");
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("absent.csv"), std::string::npos);
  std::ofstream(path) << "x,y,z,nx,ny,nz\n1,2,3,0,0,0\n";
  EXPECT_EQ(ReadPointsFile(path).status().message().rfind(path + ": line 2: column nx:", 0), 0u);
  EXPECT_EQ(ReadPointsFile(dir.path()).status().code(), StatusCode::kNotFound);
}

TEST(PointSetNameTest, ContentAddressed) {
  auto a = Parse("x,y,z,nx,ny,nz\n1,2,3,0,0,1\n4,5,6,0,1,0\n");
  auto same = Parse("nx,ny,nz,x,y,z\n0,0,1,1,2,3\n0,1,0,4.0,5,6\n# other text, same numbers\n");
  auto swapped = Parse("x,y,z,nx,ny,nz\n4,5,6,0,1,0\n1,2,3,0,0,1\n");
  auto one_bit = Parse("x,y,z,nx,ny,nz\n1,2,3.0000000000000004,0,0,1\n4,5,6,0,1,0\n");
  auto fewer = Parse("x,y,z,nx,ny,nz\n1,2,3,0,0,1\n");
  ASSERT_TRUE(a.ok() && same.ok() && swapped.ok() && one_bit.ok() && fewer.ok());
  const std::string name = PointSetName(*a);
  EXPECT_TRUE(std::regex_match(name, std::regex("points-[0-9a-f]{16}"))) << name;
  EXPECT_EQ(PointSetName(*same), name);
  EXPECT_NE(PointSetName(*swapped), name);
  EXPECT_NE(PointSetName(*one_bit), name);
  EXPECT_NE(PointSetName(*fewer), name);
  // The name is a pure function of the numbers: fixed across builds and hosts.
  v1::PointSet empty;
  EXPECT_EQ(PointSetName(empty), PointSetName(v1::PointSet()));
}

}  // namespace
}  // namespace relight::client
