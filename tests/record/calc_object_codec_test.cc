// The record codec's calculation objects and layout through a real store:
// each object is its own resource ("calc/<name>"), read back bit-identical;
// every inconsistency a stored object can have is DATA_LOSS naming it and
// drops that object alone; another format is a cache miss.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <limits>

#include "relight/internal/stored.pb.h"
#include "server/record/record_codec.h"
#include "storage/sqlite_scene_store.h"
#include "tests/storage/storage_test_util.h"

namespace relight::record {
namespace {

using storage::SqliteSceneStore;
using storage::StreamKind;
using storage::StreamOf;
using storage::StreamRef;
using storage::testing::TempDir;

constexpr int kPatches = 12;

std::unique_ptr<SqliteSceneStore> OpenWithScene(const std::string& path, const std::string& key) {
  auto store = SqliteSceneStore::Open(path, {});
  EXPECT_TRUE(store.ok()) << store.status().ToString();
  const StreamRef scene[] = {StreamOf("scene", StreamKind::kScene, "opaque to the codec here")};
  EXPECT_TRUE((*store)->PutScene(key, "room", scene).ok());
  return std::move(store).value();
}

// A work-plane grid of 2 m x 1 m at 0.5 m (4 x 2 points), with factors to
// patches 1, 5 and 9 whose bits are all distinct.
CalcObjectRecord DeskRecord(std::string name = "desk") {
  CalcObjectRecord r;
  r.object.set_name(std::move(name));
  v1::WorkPlane* plane = r.object.mutable_workplane();
  plane->set_height_m(0.8);
  for (double v : {0.0, 0.0, 2.0, 1.0}) plane->add_area(v);
  r.object.set_spacing_m(0.5);
  auto grid = engine::HorizontalGrid(0, 0, 2, 1, 0.8, 0.5);
  EXPECT_TRUE(grid.ok()) << grid.status().ToString();
  r.grid = std::move(grid).value();
  r.columns = {1, 5, 9};
  r.factors.resize(r.grid.points.size() * r.columns.size());
  for (std::size_t i = 0; i < r.factors.size(); ++i) {
    r.factors[i] = std::ldexp(1.0f + float(i) / 97.0f, -int(i % 40));  // subnormal-free, distinct
  }
  r.factors[1] = -0.0f;
  r.factors[2] = std::numeric_limits<float>::denorm_min();
  return r;
}

// Two explicit points (their areas 0, no cells, no frame).
CalcObjectRecord PointsRecord(std::string name = "meters") {
  CalcObjectRecord r;
  r.object.set_name(std::move(name));
  v1::PointSet* points = r.object.mutable_points();
  for (double v : {0.5, 0.5, 1.2, 1.5, 0.25, 1.7}) points->add_positions_m(v);
  for (double v : {0.0, 0.0, 1.0, 1.0, 0.0, 0.0}) points->add_normals(v);
  r.grid.points = {{{0.5, 0.5, 1.2}, {0, 0, 1}}, {{1.5, 0.25, 1.7}, {1, 0, 0}}};
  r.grid.area_m2 = {0, 0};
  r.columns = {0, 11};
  r.factors = {0.125f, 0.25f, 0.5f, 1.0f};
  return r;
}

void ExpectSameRecord(const CalcObjectRecord& want, const CalcObjectRecord& got) {
  EXPECT_EQ(got.object.SerializeAsString(), want.object.SerializeAsString());
  ASSERT_EQ(got.grid.points.size(), want.grid.points.size());
  for (std::size_t i = 0; i < want.grid.points.size(); ++i) {
    EXPECT_EQ(got.grid.points[i].position_m, want.grid.points[i].position_m) << i;
    EXPECT_EQ(got.grid.points[i].normal, want.grid.points[i].normal) << i;
  }
  EXPECT_EQ(got.grid.area_m2, want.grid.area_m2);
  EXPECT_EQ(got.grid.cell, want.grid.cell);
  EXPECT_EQ(got.grid.nu, want.grid.nu);
  EXPECT_EQ(got.grid.nv, want.grid.nv);
  EXPECT_EQ(got.grid.spacing_m, want.grid.spacing_m);
  EXPECT_EQ(got.grid.cell_u_m, want.grid.cell_u_m);
  EXPECT_EQ(got.grid.cell_v_m, want.grid.cell_v_m);
  EXPECT_EQ(got.grid.origin_m, want.grid.origin_m);
  EXPECT_EQ(got.grid.u_dir, want.grid.u_dir);
  EXPECT_EQ(got.grid.v_dir, want.grid.v_dir);
  EXPECT_EQ(got.columns, want.columns);
  ASSERT_EQ(got.factors.size(), want.factors.size());
  EXPECT_EQ(std::memcmp(got.factors.data(), want.factors.data(), want.factors.size() * 4), 0);
}

TEST(CalcObjectCodec, RoundTripsBitIdenticalEachObjectItsOwnResource) {
  TempDir dir;
  auto store = OpenWithScene(dir.File("cache.db"), "k");
  const CalcObjectRecord desk = DeskRecord(), meters = PointsRecord();
  ASSERT_EQ(desk.grid.points.size(), 8u);
  ASSERT_TRUE(PutCalcObject(*store, "k", kPatches, desk).ok());
  ASSERT_TRUE(PutCalcObject(*store, "k", kPatches, meters).ok());
  auto got = GetCalcObject(*store, "k", "desk", kPatches);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ExpectSameRecord(desk, *got);
  auto pts = GetCalcObject(*store, "k", "meters", kPatches);
  ASSERT_TRUE(pts.ok()) << pts.status().ToString();
  ExpectSameRecord(meters, *pts);

  auto info = store->Stat("k");
  ASSERT_TRUE(info.ok());
  const storage::ResourceInfo* r = storage::FindResource(*info, "calc/desk");
  ASSERT_NE(r, nullptr);
  EXPECT_EQ(r->summary.format_version, kCalcObjectFormat);
  EXPECT_EQ(r->summary.version, kCalcObjectVersion);
  auto raw = store->GetResource("k", "calc/desk");
  ASSERT_TRUE(raw.ok());
  EXPECT_EQ(raw->streams.size(), 2u);
  EXPECT_EQ(raw->streams.at("calc/factors").size(), desk.factors.size() * 4);
  EXPECT_EQ(std::memcmp(raw->streams.at("calc/factors").data(), desk.factors.data(),
                        desk.factors.size() * 4),
            0);  // float32 little-endian, point-major

  // Replacing one leaves the other alone.
  CalcObjectRecord desk2 = DeskRecord();
  desk2.columns = {2};
  desk2.factors.assign(desk2.grid.points.size(), 0.75f);
  ASSERT_TRUE(PutCalcObject(*store, "k", kPatches, desk2).ok());
  got = GetCalcObject(*store, "k", "desk", kPatches);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ExpectSameRecord(desk2, *got);
  pts = GetCalcObject(*store, "k", "meters", kPatches);
  ASSERT_TRUE(pts.ok()) << pts.status().ToString();
  ExpectSameRecord(meters, *pts);
  EXPECT_TRUE(store->QuarantineLog()->empty());
}

TEST(CalcObjectCodec, ListsAndDeletesObjectsLeavingTheLayout) {
  TempDir dir;
  auto store = OpenWithScene(dir.File("cache.db"), "k");
  EXPECT_EQ(ListCalcObjects(*store, "nobody").status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(ListCalcObjects(*store, "k")->empty());
  ASSERT_TRUE(PutCalcObject(*store, "k", kPatches, DeskRecord("zone:b")).ok());
  ASSERT_TRUE(PutCalcObject(*store, "k", kPatches, PointsRecord("Aisle-1")).ok());
  ASSERT_TRUE(PutCalcObject(*store, "k", kPatches, DeskRecord("desk.2")).ok());
  ASSERT_TRUE(PutLayout(*store, "k", 3, kPatches, {}).ok());  // not a calculation object
  auto names = ListCalcObjects(*store, "k");
  ASSERT_TRUE(names.ok()) << names.status().ToString();
  EXPECT_EQ(*names, (std::vector<std::string>{"Aisle-1", "desk.2", "zone:b"}));

  ASSERT_TRUE(DeleteCalcObject(*store, "k", "desk.2").ok());
  EXPECT_EQ(DeleteCalcObject(*store, "k", "desk.2").code(), StatusCode::kNotFound);
  EXPECT_EQ(DeleteCalcObject(*store, "nobody", "desk.2").code(), StatusCode::kNotFound);
  EXPECT_EQ(GetCalcObject(*store, "k", "desk.2", kPatches).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(*ListCalcObjects(*store, "k"), (std::vector<std::string>{"Aisle-1", "zone:b"}));
  auto zone = GetCalcObject(*store, "k", "zone:b", kPatches);
  ASSERT_TRUE(zone.ok()) << zone.status().ToString();
  ExpectSameRecord(DeskRecord("zone:b"), *zone);
  auto layout = GetLayout(*store, "k", kPatches);
  ASSERT_TRUE(layout.ok()) << layout.status().ToString();
  EXPECT_EQ(layout->version, 3u);
  EXPECT_TRUE(store->QuarantineLog()->empty());  // a deletion is not a quarantine
}

TEST(CalcObjectCodec, PutRefusesAnInconsistentRecordAndWritesNothing) {
  TempDir dir;
  auto store = OpenWithScene(dir.File("cache.db"), "k");
  struct Case {
    const char* what;
    std::function<void(CalcObjectRecord&)> spoil;
  };
  const Case cases[] = {
      {"ascending",
       [](CalcObjectRecord& r) {
         r.columns = {5, 1, 9};
       }},
      {"ascending",
       [](CalcObjectRecord& r) {
         r.columns = {1, 1, 9};
       }},
      {"outside",
       [](CalcObjectRecord& r) {
         r.columns = {1, 5, kPatches};
       }},
      {"outside",
       [](CalcObjectRecord& r) {
         r.columns = {-1, 5, 9};
       }},
      {"factors for", [](CalcObjectRecord& r) { r.factors.pop_back(); }},
      {"areas for", [](CalcObjectRecord& r) { r.grid.area_m2.pop_back(); }},
      {"cells for", [](CalcObjectRecord& r) { r.grid.cell.pop_back(); }},
      {"not unit", [](CalcObjectRecord& r) { r.grid.points[3].normal.z = 1 + 2e-6; }},
      {"non-finite", [](CalcObjectRecord& r) { r.grid.points[2].position_m.x = std::nan(""); }},
      {"non-finite", [](CalcObjectRecord& r) { r.grid.area_m2[0] = -1; }},
      {"resource name", [](CalcObjectRecord& r) { r.object.set_name("a desk"); }},
  };
  for (const Case& c : cases) {
    CalcObjectRecord r = DeskRecord();
    c.spoil(r);
    const Status st = PutCalcObject(*store, "k", kPatches, r);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << c.what << ": " << st.ToString();
    EXPECT_NE(st.message().find(c.what), std::string::npos) << st.ToString();
  }
  EXPECT_TRUE(ListCalcObjects(*store, "k")->empty());
  // A normal within 1e-6 of unit length is fine.
  CalcObjectRecord r = DeskRecord();
  r.grid.points[3].normal.z = 1 + 5e-7;
  EXPECT_TRUE(PutCalcObject(*store, "k", kPatches, r).ok());
  EXPECT_EQ(PutCalcObject(*store, "nobody", kPatches, DeskRecord()).code(), StatusCode::kNotFound);
}

// Rewrites the stored resource "calc/desk" of "k" as `tamper` makes it (its
// streams, its summary), with intact checksums: only the codec can tell.
void Tamper(storage::SceneStore& store,
            const std::function<void(std::map<std::string, std::string, std::less<>>&,
                                     storage::ResourceSummary&)>& tamper) {
  auto stored = store.GetResource("k", "calc/desk");
  ASSERT_TRUE(stored.ok()) << stored.status().ToString();
  tamper(stored->streams, stored->summary);
  std::vector<StreamRef> refs;
  for (const auto& [role, bytes] : stored->streams) {
    refs.push_back(StreamOf(role, StreamKind::kResource, bytes));
  }
  ASSERT_TRUE(store.PutResource("k", "calc/desk", stored->summary, refs).ok());
}

// Applies `edit` to the stored meta of "calc/desk".
void EditMeta(storage::SceneStore& store,
              const std::function<void(internal::StoredCalcObject&)>& edit) {
  Tamper(store, [&](auto& streams, auto&) {
    internal::StoredCalcObject meta;
    ASSERT_TRUE(meta.ParseFromString(streams.at("calc/meta")));
    edit(meta);
    streams["calc/meta"] = meta.SerializeAsString();
  });
}

TEST(CalcObjectCodec, EveryInconsistencyIsDataLossNamingItAndDropsThatObjectOnly) {
  using Meta = internal::StoredCalcObject;
  using Streams = std::map<std::string, std::string, std::less<>>;
  struct Case {
    const char* what;  // in the message
    std::function<void(storage::SceneStore&)> spoil;
    int num_patches = kPatches;  // asked for by the reader
  };
  const Case cases[] = {
      {"lacks its meta or factors",
       [](auto& s) { Tamper(s, [](Streams& st, auto&) { st.erase("calc/factors"); }); }},
      {"lacks its meta or factors",
       [](auto& s) { Tamper(s, [](Streams& st, auto&) { st.erase("calc/meta"); }); }},
      {"streams its meta does not describe",
       [](auto& s) { Tamper(s, [](Streams& st, auto&) { st["calc/extra"] = "x"; }); }},
      {"does not parse",
       [](auto& s) { Tamper(s, [](Streams& st, auto&) { st["calc/meta"] = "\xff\xff\xff"; }); }},
      {"partial float",
       [](auto& s) { Tamper(s, [](Streams& st, auto&) { st["calc/factors"].push_back('x'); }); }},
      {"meta is of format", [](auto& s) { EditMeta(s, [](Meta& m) { m.set_format_version(2); }); }},
      {"names object",
       [](auto& s) { EditMeta(s, [](Meta& m) { m.mutable_object()->set_name("x"); }); }},
      {"the scene has 13", [](auto&) {}, 13},
      {"position", [](auto& s) { EditMeta(s, [](Meta& m) { m.add_positions_m(0); }); }},
      {"normal", [](auto& s) { EditMeta(s, [](Meta& m) { m.mutable_normals()->RemoveLast(); }); }},
      {"area", [](auto& s) { EditMeta(s, [](Meta& m) { m.add_areas_m2(1); }); }},
      {"cell", [](auto& s) { EditMeta(s, [](Meta& m) { m.add_cells(1); }); }},
      {"frame", [](auto& s) { EditMeta(s, [](Meta& m) { m.clear_frame(); }); }},
      {"its meta says",
       [](auto& s) { EditMeta(s, [](Meta& m) { m.set_factors_bytes(m.factors_bytes() + 4); }); }},
      {"factors for 8 points x 4 columns",
       [](auto& s) { EditMeta(s, [](Meta& m) { m.add_columns(10); }); }},
      {"ascending", [](auto& s) { EditMeta(s, [](Meta& m) { m.set_columns(1, 9); }); }},
      {"outside the 12 patches",
       [](auto& s) { EditMeta(s, [](Meta& m) { m.set_columns(2, kPatches); }); }},
      {"non-finite",
       [](auto& s) {
         EditMeta(s,
                  [](Meta& m) { m.set_positions_m(4, std::numeric_limits<double>::infinity()); });
       }},
      {"non-finite",
       [](auto& s) { EditMeta(s, [](Meta& m) { m.set_areas_m2(7, std::nan("")); }); }},
      {"not unit", [](auto& s) { EditMeta(s, [](Meta& m) { m.set_normals(5, 1 + 2e-6); }); }},
      {"non-finite spacing or frame",
       [](auto& s) { EditMeta(s, [](Meta& m) { m.set_frame(4, std::nan("")); }); }},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    TempDir dir;
    auto store = OpenWithScene(dir.File("cache.db"), "k");
    ASSERT_TRUE(PutCalcObject(*store, "k", kPatches, DeskRecord()).ok());
    ASSERT_TRUE(PutCalcObject(*store, "k", kPatches, PointsRecord()).ok());
    c.spoil(*store);
    auto got = GetCalcObject(*store, "k", "desk", c.num_patches);
    EXPECT_EQ(got.status().code(), StatusCode::kDataLoss) << got.status().ToString();
    EXPECT_NE(got.status().message().find(c.what), std::string::npos) << got.status().ToString();
    EXPECT_NE(got.status().message().find("calculation object desk"), std::string::npos)
        << got.status().ToString();
    // Dropped, with the reason logged; the other object stays.
    EXPECT_EQ(GetCalcObject(*store, "k", "desk", kPatches).status().code(), StatusCode::kNotFound);
    EXPECT_EQ(*ListCalcObjects(*store, "k"), (std::vector<std::string>{"meters"}));
    EXPECT_TRUE(GetCalcObject(*store, "k", "meters", kPatches).ok());
    auto log = store->QuarantineLog();
    ASSERT_TRUE(log.ok());
    ASSERT_EQ(log->size(), 1u);
    EXPECT_NE((*log)[0].reason.find("resource calc/desk dropped: "), std::string::npos)
        << (*log)[0].reason;
    EXPECT_NE((*log)[0].reason.find(c.what), std::string::npos) << (*log)[0].reason;
  }
}

TEST(CalcObjectCodec, AnotherFormatIsACacheMissAndIsDropped) {
  TempDir dir;
  auto store = OpenWithScene(dir.File("cache.db"), "k");
  ASSERT_TRUE(PutCalcObject(*store, "k", kPatches, DeskRecord()).ok());
  Tamper(*store, [](auto&, storage::ResourceSummary& summary) { summary.format_version = 2; });
  auto got = GetCalcObject(*store, "k", "desk", kPatches);
  EXPECT_EQ(got.status().code(), StatusCode::kNotFound) << got.status().ToString();
  EXPECT_NE(got.status().message().find("unsupported format"), std::string::npos)
      << got.status().ToString();
  EXPECT_TRUE(ListCalcObjects(*store, "k")->empty());
  ASSERT_EQ(store->QuarantineLog()->size(), 1u);
}

TEST(CalcObjectCodec, StorageDamageIsDataLossAndDropsTheObject) {
  TempDir dir;
  auto store = OpenWithScene(dir.File("cache.db"), "k");
  ASSERT_TRUE(PutCalcObject(*store, "k", kPatches, DeskRecord()).ok());
  store.reset();  // one byte of the factors changed under their checksums
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(dir.File("cache.db").c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db,
                           "UPDATE chunks SET data = x'5a' || substr(data, 2) WHERE stream_id = "
                           "(SELECT id FROM streams WHERE role = 'calc/factors')",
                           nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);
  }
  auto reopened = SqliteSceneStore::Open(dir.File("cache.db"), {});
  ASSERT_TRUE(reopened.ok());
  auto got = GetCalcObject(**reopened, "k", "desk", kPatches);
  EXPECT_EQ(got.status().code(), StatusCode::kDataLoss) << got.status().ToString();
  EXPECT_TRUE(ListCalcObjects(**reopened, "k")->empty());
}

TEST(LayoutCodec, LayoutIsTheLayoutResource) {
  TempDir dir;
  auto store = OpenWithScene(dir.File("cache.db"), "k");
  EXPECT_EQ(GetLayout(*store, "k", 2).status().code(), StatusCode::kNotFound);
  v1::Luminaire lum;
  lum.set_name("L1");
  const std::vector<float> direct = {1, 2}, radiosity = {1, 2, 3, 4, 5, 6};
  const LuminaireRecordRef refs[] = {{&lum, direct, radiosity}};
  ASSERT_TRUE(PutLayout(*store, "k", 9, 2, refs).ok());
  auto info = store->Stat("k");
  ASSERT_TRUE(info.ok());
  const storage::ResourceInfo* r = storage::FindResource(*info, kLayoutResource);
  ASSERT_NE(r, nullptr);
  EXPECT_EQ(r->summary.version, 9u);
  EXPECT_EQ(r->summary.format_version, kLayoutFormat);
  auto got = GetLayout(*store, "k", 2);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->version, 9u);
  ASSERT_EQ(got->luminaires.size(), 1u);
  EXPECT_EQ(got->luminaires[0].spec.name(), "L1");
  EXPECT_EQ(got->luminaires[0].direct, direct);
  EXPECT_EQ(got->luminaires[0].radiosity, radiosity);
  // Read for another patch count: inconsistent, dropped alone.
  EXPECT_EQ(GetLayout(*store, "k", 3).status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(store->GetResource("k", "layout").status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(store->Stat("k").ok());
}

}  // namespace
}  // namespace relight::record
