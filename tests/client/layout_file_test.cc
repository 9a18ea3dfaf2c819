// Unit tests of the luminaire layout reader (client/layout_file.h): columns
// by header name, defaults, photometric files relative to the layout, and
// one test per error, each checking the "LAYOUT: line N: column COL:" form.
#include "client/layout_file.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>

#include "tests/support/temp_dir.h"

namespace relight::client {
namespace {

using relight::testing::TempDir;

constexpr const char* kIes = "IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 3 1 1 2 0 0 0\n";
constexpr const char* kLdt = "Test luminaire\n1\n0\n";

// Photometric files from memory, counting reads by path.
struct FakeFiles {
  std::map<std::string, std::string> texts;
  std::map<std::string, int> reads;
  PhotometryReader Reader() {
    return [this](const std::string& path) -> StatusOr<std::string> {
      ++reads[path];
      auto it = texts.find(path);
      if (it == texts.end()) return NotFoundError("No such file or directory");
      return it->second;
    };
  }
};

StatusOr<std::vector<v1::Luminaire>> Parse(const std::string& text) {
  FakeFiles files;
  files.texts["lib/a.ies"] = kIes;
  return ParseLayoutText(text, "room.csv", "lib", files.Reader());
}

TEST(LayoutFileTest, ColumnsByNameAnyOrderWithDefaults) {
  FakeFiles files;
  files.texts["lib/ies/down.IES"] = kIes;
  files.texts["lib/wall.ldt"] = kLdt;
  files.texts["/abs/b.ies"] = "absolute";
  const std::string text =
      "\xEF\xBB\xBF"  // a byte-order mark, as spreadsheets write it
      "# a comment before the header\n"
      "z, y, x, name, photometry, circuit, aim_x, aim_y, aim_z, spin_deg, multiplier, r, g, b\r\n"
      "\n"
      "2.8,1,0.5,d1,ies/down.IES,downlights,,,,,,,,\r\n"
      "  # an indented comment\n"
      "2.8,2,0.5,d2,ies/down.IES,downlights,0,0,0,90,0.5,1,0.8,0.6\n"
      "1.5,0,3,\"wall, left\",wall.ldt,,1,0,0,,,,,\n"
      "3,3,3,bulb,isotropic:1200,,0,0,1,-45,0,,,\n"
      "3,3,3,abs,/abs/b.ies,,,,,,,,,\n";
  auto ls = ParseLayoutText(text, "room.csv", "lib", files.Reader());
  ASSERT_TRUE(ls.ok()) << ls.status().ToString();
  ASSERT_EQ(ls->size(), 5u);
  const v1::Luminaire& d1 = (*ls)[0];
  EXPECT_EQ(d1.name(), "d1");
  EXPECT_EQ(d1.circuit(), "downlights");
  EXPECT_EQ(d1.position_m().x(), 0.5);
  EXPECT_EQ(d1.position_m().y(), 1);
  EXPECT_EQ(d1.position_m().z(), 2.8);
  EXPECT_EQ(d1.photometry().ies(), kIes);  // by extension, any case
  EXPECT_EQ(d1.photometry().file_name(), "ies/down.IES");
  ASSERT_TRUE(d1.has_aim());  // empty: straight down, sent explicitly (z up by default)
  EXPECT_EQ(d1.aim().x(), 0);
  EXPECT_EQ(d1.aim().y(), 0);
  EXPECT_EQ(d1.aim().z(), -1);
  EXPECT_EQ(d1.spin_deg(), 0);
  EXPECT_FALSE(d1.has_multiplier());
  EXPECT_FALSE(d1.has_color());

  const v1::Luminaire& d2 = (*ls)[1];
  ASSERT_TRUE(d2.has_aim());  // (0, 0, 0) is straight down too
  EXPECT_EQ(d2.aim().z(), -1);
  EXPECT_EQ(d2.spin_deg(), 90);
  ASSERT_TRUE(d2.has_multiplier());
  EXPECT_EQ(d2.multiplier(), 0.5);
  ASSERT_TRUE(d2.has_color());
  EXPECT_FLOAT_EQ(d2.color().g(), 0.8f);

  const v1::Luminaire& wall = (*ls)[2];
  EXPECT_EQ(wall.name(), "wall, left");
  EXPECT_EQ(wall.circuit(), "");  // the server takes the luminaire's own name
  EXPECT_EQ(wall.photometry().eulumdat(), kLdt);
  EXPECT_EQ(wall.photometry().file_name(), "wall.ldt");
  ASSERT_TRUE(wall.has_aim());
  EXPECT_EQ(wall.aim().x(), 1);

  const v1::Luminaire& bulb = (*ls)[3];
  EXPECT_EQ(bulb.photometry().source_case(), v1::Photometry::kIsotropicLm);
  EXPECT_EQ(bulb.photometry().isotropic_lm(), 1200);
  EXPECT_EQ(bulb.aim().z(), 1);
  EXPECT_EQ(bulb.spin_deg(), -45);
  ASSERT_TRUE(bulb.has_multiplier());  // 0 is a value, not "unset"
  EXPECT_EQ(bulb.multiplier(), 0);

  EXPECT_EQ((*ls)[4].photometry().ies(), "absolute");  // absolute paths are not joined

  // Each file once, however many luminaires share it.
  EXPECT_EQ(files.reads["lib/ies/down.IES"], 1);
  EXPECT_EQ(files.reads.size(), 3u);
}

TEST(LayoutFileTest, OnlyNamePhotometryAndPositionAreRequired) {
  auto ls = Parse("name,photometry,x,y,z\nd1,a.ies,0,0,3\n");
  ASSERT_TRUE(ls.ok()) << ls.status().ToString();
  ASSERT_EQ(ls->size(), 1u);
  EXPECT_EQ((*ls)[0].photometry().ies(), kIes);
  auto empty = Parse("name,photometry,x,y,z\n# nothing yet\n");
  ASSERT_TRUE(empty.ok()) << empty.status().ToString();
  EXPECT_TRUE(empty->empty());  // a header alone: an empty layout (clears it)
}

TEST(LayoutFileTest, StraightDownIsMinusTheUpAxis) {
  const std::string text =
      "name,photometry,x,y,z,aim_x,aim_y,aim_z\n"
      "empty,a.ies,0,0,3,,,\n"
      "zero,a.ies,0,0,3,0,0,0\n"
      "given,a.ies,0,0,3,1,0,0\n";
  FakeFiles files;
  files.texts["lib/a.ies"] = kIes;
  // y up (the Cornell box, OBJ files): straight down is -y.
  auto y_up = ParseLayoutText(text, "room.csv", "lib", files.Reader(), Vec3{0, 1, 0});
  ASSERT_TRUE(y_up.ok()) << y_up.status().ToString();
  ASSERT_EQ(y_up->size(), 3u);
  for (std::size_t k = 0; k < 2; ++k) {
    const v1::Luminaire& l = (*y_up)[k];
    ASSERT_TRUE(l.has_aim()) << l.name();
    EXPECT_EQ(l.aim().x(), 0) << l.name();
    EXPECT_EQ(l.aim().y(), -1) << l.name();
    EXPECT_EQ(l.aim().z(), 0) << l.name();
    // +0, not -0: a table or JSON of the layout shows "0", not "-0".
    EXPECT_FALSE(std::signbit(l.aim().x())) << l.name();
    EXPECT_FALSE(std::signbit(l.aim().z())) << l.name();
  }
  // An aim that is given is kept whatever is up.
  EXPECT_EQ((*y_up)[2].aim().x(), 1);
  EXPECT_EQ((*y_up)[2].aim().y(), 0);

  // No axis given: z up, so straight down is -z, as the server's default.
  auto z_up = ParseLayoutText(text, "room.csv", "lib", files.Reader());
  ASSERT_TRUE(z_up.ok()) << z_up.status().ToString();
  EXPECT_EQ((*z_up)[0].aim().z(), -1);
  EXPECT_EQ((*z_up)[1].aim().z(), -1);
  EXPECT_EQ((*z_up)[1].aim().y(), 0);

  // Any axis, a negative one too: -x up aims along +x.
  auto minus_x = ParseLayoutText(text, "room.csv", "lib", files.Reader(), Vec3{-1, 0, 0});
  ASSERT_TRUE(minus_x.ok()) << minus_x.status().ToString();
  EXPECT_EQ((*minus_x)[0].aim().x(), 1);
  EXPECT_EQ((*minus_x)[0].aim().z(), 0);
}

TEST(LayoutFileTest, ReadLayoutFilePassesTheUpAxisOn) {
  TempDir dir;
  dir.Write("a.ies", kIes);
  const std::string layout = dir.Write("l.csv", "name,photometry,x,y,z\nd1,a.ies,0,0.5,0\n");
  auto ls = ReadLayoutFile(layout, Vec3{0, 1, 0});
  ASSERT_TRUE(ls.ok()) << ls.status().ToString();
  ASSERT_EQ(ls->size(), 1u);
  EXPECT_EQ((*ls)[0].aim().y(), -1);
  EXPECT_EQ((*ls)[0].aim().z(), 0);
}

TEST(LayoutFileTest, ReadsFilesRelativeToTheLayoutsFolder) {
  TempDir dir;
  std::filesystem::create_directories(dir.File("site/ies"));
  dir.Write("site/ies/down.ies", kIes);
  dir.Write("site/wall.LDT", kLdt);
  const std::string layout =
      dir.Write("site/layout.csv",
                "name,circuit,photometry,x,y,z,aim_x,aim_y,aim_z,spin_deg,multiplier\n"
                "d1,c,ies/down.ies,1,1,3,,,,,\n"
                "d2,c,ies/down.ies,2,1,3,,,,,\n"
                "w,,wall.LDT,0,1,2,1,0,0,,\n");
  auto ls = ReadLayoutFile(layout);
  ASSERT_TRUE(ls.ok()) << ls.status().ToString();
  ASSERT_EQ(ls->size(), 3u);
  EXPECT_EQ((*ls)[1].photometry().ies(), kIes);
  EXPECT_EQ((*ls)[2].photometry().eulumdat(), kLdt);

  auto missing = ReadLayoutFile(dir.File("site/absent.csv"));
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("absent.csv"), std::string::npos);

  dir.Write("site/bad.csv", "name,photometry,x,y,z\nd1,ies/nope.ies,0,0,3\n");
  auto unreadable = ReadLayoutFile(dir.File("site/bad.csv"));
  EXPECT_EQ(unreadable.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(unreadable.status().message(),
            dir.File("site/bad.csv") + ": line 2: column photometry: cannot read " +
                dir.File("site/ies/nope.ies") + ": No such file or directory");
}

TEST(LayoutFileTest, EveryErrorNamesLineAndColumn) {
  struct Case {
    std::string text, expect;
  };
  const std::string h = "name,circuit,photometry,x,y,z,aim_x,aim_y,aim_z,spin_deg,multiplier\n";
  const std::vector<Case> cases = {
      {"", "room.csv: line 1: column name: no header line"},
      {"# only a comment\n", "room.csv: line 1: column name: no header line"},
      {"name,photometry,x,y\n", "room.csv: line 1: column z: missing from the header (required)"},
      {"photometry,x,y,z\n", "room.csv: line 1: column name: missing from the header"},
      {"name,photometry,x,y,z,colour\n", "room.csv: line 1: column colour: unknown column"},
      {"name,photometry,x,y,z,x\n", "room.csv: line 1: column x: given twice in the header"},
      {"name,photometry,x,y,z,aim_x,aim_y\n",
       "room.csv: line 1: column aim_z: missing from the header (aim_x, aim_y and aim_z go "
       "together)"},
      {"name,photometry,x,y,z,r\n", "room.csv: line 1: column g: missing from the header"},
      {"name,photometry,,x,y,z\n", "room.csv: line 1: column 3: empty column name"},
      {h + "d1,c,a.ies,0,0,3,,,,,\nd2,c,a.ies,0,0,abc,,,,,\n",
       "room.csv: line 3: column z: \"abc\" is not a number"},
      {h + "d1,c,a.ies,0,0,3m,,,,,\n", "room.csv: line 2: column z: \"3m\" is not a number"},
      {h + "d1,c,a.ies,nan,0,3,,,,,\n", "room.csv: line 2: column x: nan is not finite"},
      {h + "d1,c,a.ies,0,inf,3,,,,,\n", "room.csv: line 2: column y: inf is not finite"},
      {h + "d1,c,a.ies,0,0,1e999,,,,,\n", "room.csv: line 2: column z: 1e999 is out of range"},
      {h + "d1,c,a.ies,0,,3,,,,,\n", "room.csv: line 2: column y: empty (a number is required)"},
      {h + "d1,c,a.ies,0,0,3,,,,,-1\n",
       "room.csv: line 2: column multiplier: -1 is negative (expected >= 0)"},
      {h + "d1,c,a.ies,0,0,3,,,,x,\n", "room.csv: line 2: column spin_deg: \"x\" is not a number"},
      {h + "d1,c,a.ies,0,0,3,1,,0,,\n", "room.csv: line 2: column aim_y: empty while the others"},
      {h + ",c,a.ies,0,0,3,,,,,\n", "room.csv: line 2: column name: empty name"},
      {h + "d1,c,a.ies,0,0,3,,,,,\n\n# gap\nd1,c,a.ies,1,0,3,,,,,\n",
       "room.csv: line 5: column name: \"d1\" is already on line 2"},
      {h + "d1,c,,0,0,3,,,,,\n", "room.csv: line 2: column photometry: empty"},
      {h + "d1,c,a.txt,0,0,3,,,,,\n",
       "room.csv: line 2: column photometry: \"a.txt\": unknown format \".txt\""},
      {h + "d1,c,isotropic:-5,0,0,3,,,,,\n",
       "room.csv: line 2: column photometry: \"isotropic:-5\": expected isotropic:LUMENS"},
      {h + "d1,c,isotropic:lots,0,0,3,,,,,\n",
       "room.csv: line 2: column photometry: \"isotropic:lots\": expected"},
      {h + "d1,c,missing.ies,0,0,3,,,,,\n",
       "room.csv: line 2: column photometry: cannot read lib/missing.ies: No such file"},
      {h + "d1,c,a.ies,0,0,3,,,,\n",
       "room.csv: line 2: column multiplier: missing (the line has 10 of the header's 11 fields)"},
      {h + "d1,c,a.ies,0,0,3,,,,,,\n", "room.csv: line 2: column 12: beyond the header's 11"},
      {h + "\"d1,c,a.ies,0,0,3,,,,,\n", "room.csv: line 2: column name: unterminated quote"},
      {h + "\"d1\"x,c,a.ies,0,0,3,,,,,\n",
       "room.csv: line 2: column name: text after the closing quote"},
      {"name,photometry,x,y,z,r,g,b\nd1,a.ies,0,0,3,1,-1,1\n",
       "room.csv: line 2: column g: -1 is negative"},
      {"name,photometry,x,y,z,r,g,b\nd1,a.ies,0,0,3,1,,1\n",
       "room.csv: line 2: column g: empty while the others of r, g, b are set"},
  };
  for (const Case& c : cases) {
    auto ls = Parse(c.text);
    ASSERT_FALSE(ls.ok()) << c.text;
    EXPECT_EQ(ls.status().code(), StatusCode::kInvalidArgument) << c.text;
    EXPECT_EQ(ls.status().message().rfind(c.expect, 0), 0u)
        << "text:\n"
        << c.text << "message: " << ls.status().message() << "\nexpected to start: " << c.expect;
  }
}

TEST(LayoutFileTest, QuotedFieldsKeepCommasQuotesAndBlanks) {
  auto ls =
      Parse("name,circuit,photometry,x,y,z\n\"a \"\"big\"\" one\" , \" c, 1 \",a.ies,0,0,3\n");
  ASSERT_TRUE(ls.ok()) << ls.status().ToString();
  EXPECT_EQ((*ls)[0].name(), "a \"big\" one");
  EXPECT_EQ((*ls)[0].circuit(), " c, 1 ");
}

}  // namespace
}  // namespace relight::client
