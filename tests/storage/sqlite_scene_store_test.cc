#include "storage/sqlite_scene_store.h"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <xxhash.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <span>
#include <thread>

#include "server/record/legacy_factor_format.h"
#include "storage/chunked_stream.h"
#include "tests/storage/storage_test_util.h"

namespace relight::storage {
namespace {

using engine::RadiositySystem;
using engine::Scalar;
using record::EmitterResponse;
using record::GetFactor;
using record::PutFactor;
using testing::FabricatedSystem;
using testing::GetRecord;
using testing::MakeRecord;
using testing::PutRecord;
using testing::RealSystem;
using testing::SameSystem;
using testing::SceneRecord;
using testing::SystemFingerprint;
using testing::TempDir;

using Options = SqliteSceneStore::Options;

Options Opt(int64_t budget_bytes, int64_t chunk_bytes = int64_t{1} << 20,
            int64_t max_file_bytes = 0, StoreHooks* hooks = nullptr) {
  Options o;
  o.budget_bytes = budget_bytes;
  o.chunk_bytes = chunk_bytes;
  o.max_file_bytes = max_file_bytes;
  o.hooks = hooks;
  return o;
}

std::unique_ptr<SqliteSceneStore> OpenOrDie(const std::string& path, const Options& o = {}) {
  auto s = SqliteSceneStore::Open(path, o);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return std::move(s).value();
}

// A second, independent connection for looking at (or damaging) the file.
class RawDb {
 public:
  explicit RawDb(const std::string& path) {
    EXPECT_EQ(sqlite3_open(path.c_str(), &db_), SQLITE_OK);
    sqlite3_busy_timeout(db_, 5000);
  }
  ~RawDb() { sqlite3_close(db_); }
  int64_t Int(const std::string& sql) {
    sqlite3_stmt* s = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &s, nullptr), SQLITE_OK) << sql;
    int64_t v = -1;
    if (sqlite3_step(s) == SQLITE_ROW) v = sqlite3_column_int64(s, 0);
    sqlite3_finalize(s);
    return v;
  }
  std::string Text(const std::string& sql) {
    sqlite3_stmt* s = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &s, nullptr), SQLITE_OK) << sql;
    std::string v;
    if (sqlite3_step(s) == SQLITE_ROW) v = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
    sqlite3_finalize(s);
    return v;
  }
  void Exec(const std::string& sql) {
    char* err = nullptr;
    EXPECT_EQ(sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK)
        << sql << ": " << (err ? err : "");
    sqlite3_free(err);
  }
  // Overwrites chunk row `rowid` with `bytes` and their XXH3-64, which it
  // returns (the stream's checksum is the caller's to set).
  uint64_t ReplaceChunk(int64_t rowid, const std::string& bytes) {
    const uint64_t sum = XXH3_64bits(bytes.data(), bytes.size());
    sqlite3_stmt* s = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, "UPDATE chunks SET data = ?, xxh3 = ? WHERE rowid = ?", -1,
                                 &s, nullptr),
              SQLITE_OK);
    sqlite3_bind_blob(s, 1, bytes.data(), int(bytes.size()), SQLITE_STATIC);
    sqlite3_bind_int64(s, 2, std::bit_cast<int64_t>(sum));
    sqlite3_bind_int64(s, 3, rowid);
    EXPECT_EQ(sqlite3_step(s), SQLITE_DONE);
    sqlite3_finalize(s);
    return sum;
  }
  sqlite3* get() { return db_; }

 private:
  sqlite3* db_ = nullptr;
};

// Rewrites a factor metadata record's format version, and its trailer to
// match, as a binary writing that version would.
void SetMetaVersion(std::string* record, uint32_t version) {
  std::memcpy(record->data() + 8, &version, 4);
  const uint64_t trailer = XXH3_64bits(record->data(), record->size() - 8);
  std::memcpy(record->data() + record->size() - 8, &trailer, 8);
}

// Sets the factor manifest of `key` to what its stream rows now say, as a
// binary that wrote them would have.
void SetFactorManifest(RawDb& raw, const std::string& key) {
  auto streams = internal::ListStreams(raw.get(), key, internal::Half::kFactor);
  ASSERT_TRUE(streams.ok()) << streams.status().ToString();
  raw.Exec("UPDATE scenes SET factor_manifest = " +
           std::to_string(std::bit_cast<int64_t>(internal::ManifestChecksum(*streams))) +
           " WHERE key = '" + key + "'");
}

void ExpectSame(const RadiositySystem& a, const RadiositySystem& b) {
  std::string why;
  EXPECT_TRUE(SameSystem(a, b, &why)) << "differs in " << why;
}

std::vector<EmitterResponse> Responses(int n, int count) {
  std::vector<EmitterResponse> out;
  for (int k = 0; k < count; ++k) {
    EmitterResponse r{"circuit " + std::to_string(k), std::vector<float>(std::size_t(n) * 3)};
    for (std::size_t i = 0; i < r.radiosity.size(); ++i)
      r.radiosity[i] = float(i) * 0.5f + float(k);
    out.push_back(std::move(r));
  }
  return out;
}

// --- Resource halves: helpers ---------------------------------------------

// Deterministic bytes of `size` for a resource stream.
std::string ResourceBytes(std::size_t size, uint64_t seed) {
  std::string out(size, '\0');
  uint64_t x = seed * 0x9e3779b97f4a7c15ull + 1;
  for (char& c : out) {
    x ^= x << 13, x ^= x >> 7, x ^= x << 17;
    c = static_cast<char>(x);
  }
  return out;
}

// A resource half: "layout" and one "response/<k>" per response, each `size`
// bytes (every resource made here has these roles, so roles repeat across
// the resources of a record).
struct Resource {
  std::string name;
  ResourceSummary summary;
  std::map<std::string, std::string, std::less<>> streams;
  Status Put(SceneStore& store, std::string_view key) const {
    std::vector<StreamRef> refs;
    for (const auto& [role, bytes] : streams)
      refs.push_back(StreamOf(role, StreamKind::kResource, bytes));
    return store.PutResource(key, name, summary, refs);
  }
  int64_t bytes() const {
    int64_t n = 0;
    for (const auto& [role, b] : streams) n += static_cast<int64_t>(b.size());
    return n;
  }
};

Resource MakeResource(std::string name, uint64_t version, int responses, std::size_t size,
                      uint64_t seed) {
  Resource r;
  r.name = std::move(name);
  r.summary = {3, version};
  r.streams["layout"] = ResourceBytes(size, seed);
  for (int k = 0; k < responses; ++k) {
    r.streams["response/" + std::to_string(k)] = ResourceBytes(size, seed * 31 + uint64_t(k));
  }
  return r;
}

// The resource want.name of `key` reads back as `want`, and the row says so.
void ExpectResource(SceneStore& store, std::string_view key, const Resource& want) {
  auto got = store.GetResource(key, want.name);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->name, want.name);
  EXPECT_EQ(got->summary.version, want.summary.version);
  EXPECT_EQ(got->summary.format_version, want.summary.format_version);
  const ResourceInfo* info = FindResource(got->info, want.name);
  ASSERT_NE(info, nullptr) << want.name;
  EXPECT_EQ(info->summary.version, want.summary.version);
  EXPECT_EQ(info->summary.format_version, want.summary.format_version);
  EXPECT_EQ(info->bytes, want.bytes());
  EXPECT_TRUE(got->streams == want.streams)
      << "streams of resource " << want.name << " of " << key << " differ";
}

// The names of the resources of `key`, by name.
std::vector<std::string> ResourceNames(SceneStore& store, std::string_view key) {
  std::vector<std::string> out;
  auto list = store.ListResources(key);
  EXPECT_TRUE(list.ok()) << list.status().ToString();
  if (list.ok()) {
    for (const ResourceInfo& r : *list) out.push_back(r.name);
  }
  return out;
}

TEST(SqliteSceneStore, RoundTripRealFloatSystemSolvesIdentically) {
  TempDir dir;
  const RadiositySystem sys = RealSystem(300, Scalar::kFloat, 11);
  const std::vector<EmitterResponse> resp = Responses(300, 2);
  {
    auto store = OpenOrDie(dir.File("cache.db"));
    ASSERT_TRUE(PutRecord(*store, MakeRecord("abc123", 5000, 7000, 1)).ok());
    ASSERT_TRUE(PutFactor(*store, "abc123", sys, resp).ok());
  }
  auto store = OpenOrDie(dir.File("cache.db"));
  auto got = GetFactor(*store, "abc123");
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ExpectSame(sys, got->system);
  ASSERT_EQ(got->responses.size(), 2u);
  EXPECT_EQ(got->responses[1].name, "circuit 1");
  EXPECT_EQ(got->responses[1].radiosity, resp[1].radiosity);
  // The rebuilt system answers exactly as the original one.
  std::vector<float> e(900, 0.f), b1(900), b2(900);
  for (int i = 0; i < 900; i += 37) e[std::size_t(i)] = 3.f;
  ASSERT_TRUE(sys.Solve(e, b1).ok());
  ASSERT_TRUE(got->system.Solve(e, b2).ok());
  EXPECT_EQ(b1, b2);
}

TEST(SqliteSceneStore, RoundTripRealDoubleSystem) {
  TempDir dir;
  const RadiositySystem sys = RealSystem(200, Scalar::kDouble, 12);
  auto store = OpenOrDie(dir.File("cache.db"));
  ASSERT_TRUE(PutRecord(*store, MakeRecord("d0", 10, 10, 2)).ok());
  ASSERT_TRUE(PutFactor(*store, "d0", sys, {}).ok());
  auto got = GetFactor(*store, "d0");
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ExpectSame(sys, got->system);
  EXPECT_TRUE(got->responses.empty());
  auto info = store->Stat("d0");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(record::ScalarOf(*info), Scalar::kDouble);
  EXPECT_EQ(info->num_patches, 200);
}

TEST(SqliteSceneStore, RoundTripFactorOfManyChunksOver64MiB) {
  TempDir dir;
  // n = 6000 float: 18,003,000 scalars = 72 MB in ~69 chunk rows of 1 MiB.
  const RadiositySystem sys = FabricatedSystem<float>(6040, 40, 1, 3);
  ASSERT_GT(sys.factor_bytes(0), std::size_t{64} << 20);
  {
    auto store = OpenOrDie(dir.File("cache.db"));
    ASSERT_TRUE(PutRecord(*store, MakeRecord("big", 100, 100, 3)).ok());
    ASSERT_TRUE(PutFactor(*store, "big", sys, {}).ok());
  }
  {
    RawDb raw(dir.File("cache.db"));
    EXPECT_GT(raw.Int("SELECT num_chunks FROM streams WHERE role = 'factor/0/rfp'"), 64);
    EXPECT_EQ(raw.Int("SELECT chunk_bytes FROM streams WHERE role = 'factor/0/rfp'"), 1 << 20);
  }
  // Read on three threads (the caller and two helper connections), then on one.
  for (const int threads : {3, 1}) {
    Options o;
    o.read_threads = threads;
    auto store = OpenOrDie(dir.File("cache.db"), o);
    auto got = GetFactor(*store, "big");
    ASSERT_TRUE(got.ok()) << got.status().ToString();
    ExpectSame(sys, got->system);
  }
}

TEST(SqliteSceneStore, RoundTripSeveralFactorsAndChannelMap) {
  TempDir dir;
  const RadiositySystem sys = FabricatedSystem<double>(500, 30, 3, 4);
  auto store = OpenOrDie(dir.File("cache.db"), Opt(0, 64 << 10));
  ASSERT_TRUE(PutRecord(*store, MakeRecord("three", 1, 1, 4)).ok());
  ASSERT_TRUE(PutFactor(*store, "three", sys, {}).ok());
  auto got = GetFactor(*store, "three");
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ExpectSame(sys, got->system);
  EXPECT_EQ(got->system.report().num_factors, 3);
}

TEST(SqliteSceneStore, SceneIsStoredBeforeItsFactor) {
  TempDir dir;
  auto store = OpenOrDie(dir.File("cache.db"));
  const SceneRecord rec = MakeRecord("queued", 3 << 20, 1 << 20, 5);  // several chunks each
  ASSERT_TRUE(PutRecord(*store, rec).ok());
  auto scene = GetRecord(*store, "queued");
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  EXPECT_EQ(scene->scene_blob, rec.scene_blob);
  EXPECT_EQ(scene->patch_blob, rec.patch_blob);
  EXPECT_EQ(scene->info.name, rec.name);
  EXPECT_FALSE(scene->info.has_factor);
  EXPECT_EQ(GetFactor(*store, "queued").status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(PutFactor(*store, "queued", FabricatedSystem<float>(100, 0, 1, 5), {}).ok());
  EXPECT_TRUE(GetFactor(*store, "queued").ok());
  EXPECT_TRUE(store->Stat("queued")->has_factor);
}

TEST(SqliteSceneStore, PutFactorWithoutSceneIsNotFound) {
  TempDir dir;
  auto store = OpenOrDie(dir.File("cache.db"));
  EXPECT_EQ(PutFactor(*store, "nope", FabricatedSystem<float>(10, 0, 1, 1), {}).code(),
            StatusCode::kNotFound);
  EXPECT_EQ(GetRecord(*store, "nope").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store->Delete("nope").code(), StatusCode::kNotFound);
}

TEST(SqliteSceneStore, RejectsMalformedKeysAndResponses) {
  TempDir dir;
  auto store = OpenOrDie(dir.File("cache.db"));
  EXPECT_EQ(PutRecord(*store, MakeRecord("", 1, 1, 1)).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(PutRecord(*store, MakeRecord("a b", 1, 1, 1)).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(GetRecord(*store, "x'; DROP TABLE scenes").status().code(),
            StatusCode::kInvalidArgument);
  ASSERT_TRUE(PutRecord(*store, MakeRecord("k", 1, 1, 1)).ok());
  std::vector<EmitterResponse> bad = {{"short", std::vector<float>(5)}};
  EXPECT_EQ(PutFactor(*store, "k", FabricatedSystem<float>(10, 0, 1, 1), bad).code(),
            StatusCode::kInvalidArgument);
}

TEST(SqliteSceneStore, CloseAndReopenKeepsEverything) {
  TempDir dir;
  const RadiositySystem a = FabricatedSystem<float>(400, 10, 2, 6);
  {
    auto store = OpenOrDie(dir.File("cache.db"));
    ASSERT_TRUE(PutRecord(*store, MakeRecord("aa", 100, 200, 6)).ok());
    ASSERT_TRUE(PutRecord(*store, MakeRecord("bb", 300, 400, 7)).ok());
    ASSERT_TRUE(PutFactor(*store, "aa", a, Responses(400, 1)).ok());
  }
  auto store = OpenOrDie(dir.File("cache.db"));
  auto list = store->List();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 2u);
  EXPECT_EQ((*list)[0].key, "aa");  // most recently used first
  EXPECT_TRUE((*list)[0].has_factor);
  EXPECT_EQ((*list)[0].scene_bytes, 100);
  EXPECT_EQ((*list)[0].patch_bytes, 200);
  EXPECT_GT((*list)[0].factor_bytes, int64_t(a.factor_bytes(0) + a.factor_bytes(1)));
  // The response floats; their names are in the factor metadata (record codec).
  EXPECT_EQ((*list)[0].response_bytes, int64_t(400 * 3 * 4));
  EXPECT_EQ((*list)[1].key, "bb");
  EXPECT_FALSE((*list)[1].has_factor);
  EXPECT_GT((*list)[1].created_unix_ms, 0);
  EXPECT_EQ(GetRecord(*store, "bb")->scene_blob, MakeRecord("bb", 300, 400, 7).scene_blob);
  auto f = GetFactor(*store, "aa");
  ASSERT_TRUE(f.ok());
  ExpectSame(a, f->system);
  int64_t sum = 0;
  for (const SceneInfo& i : *list) sum += i.total_bytes();
  EXPECT_EQ(*store->TotalBytes(), sum);
}

TEST(SqliteSceneStore, CreatesTheCurrentSchemaWithWalAndLargePages) {
  TempDir dir;
  { auto store = OpenOrDie(dir.File("cache.db")); }
  RawDb raw(dir.File("cache.db"));
  EXPECT_EQ(raw.Int("PRAGMA user_version"), SqliteSceneStore::kSchemaVersion);
  EXPECT_EQ(raw.Int("PRAGMA page_size"), 65536);
  EXPECT_EQ(raw.Text("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(raw.Int("SELECT count(*) FROM sqlite_schema WHERE name IN "
                    "('scenes', 'streams', 'chunks', 'quarantine')"),
            4);
}

TEST(SqliteSceneStore, RefusesANewerSchemaAndLeavesItAlone) {
  TempDir dir;
  {
    RawDb raw(dir.File("cache.db"));
    raw.Exec("CREATE TABLE future(x); PRAGMA user_version = 99;");
  }
  auto s = SqliteSceneStore::Open(dir.File("cache.db"), {});
  EXPECT_EQ(s.status().code(), StatusCode::kFailedPrecondition) << s.status().ToString();
  RawDb raw(dir.File("cache.db"));
  EXPECT_EQ(raw.Int("PRAGMA user_version"), 99);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM sqlite_schema WHERE name = 'scenes'"), 0);
}

TEST(SqliteSceneStore, NotADatabaseIsDataLoss) {
  TempDir dir;
  {
    std::ofstream f(dir.File("cache.db"), std::ios::binary);
    f << std::string(8192, 'x');
  }
  auto s = SqliteSceneStore::Open(dir.File("cache.db"), {});
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss) << s.status().ToString();
}

// Version 1 (relight 0.0) kept whole blobs in one table, factor unchecksummed.
TEST(SqliteSceneStore, MigratesSchemaVersion1) {
  TempDir dir;
  const SceneRecord r1 = MakeRecord("old1", 2 << 20, 5000, 8);  // scene spans 2+ chunks
  const SceneRecord r2 = MakeRecord("old2", 10, 0, 9);
  {
    RawDb raw(dir.File("cache.db"));
    raw.Exec(
        "CREATE TABLE scenes(key TEXT PRIMARY KEY NOT NULL, name TEXT NOT NULL, "
        "created_unix_ms INTEGER NOT NULL, last_used_unix_ms INTEGER NOT NULL, "
        "scene BLOB NOT NULL, patches BLOB NOT NULL, factor BLOB); PRAGMA user_version = 1;");
    for (const SceneRecord* r : {&r1, &r2}) {
      sqlite3_stmt* s = nullptr;
      ASSERT_EQ(sqlite3_prepare_v2(raw.get(), "INSERT INTO scenes VALUES(?, ?, 1000, ?, ?, ?, ?)",
                                   -1, &s, nullptr),
                SQLITE_OK);
      sqlite3_bind_text(s, 1, r->key.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_text(s, 2, r->name.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_int64(s, 3, r == &r1 ? 2000 : 3000);
      sqlite3_bind_blob(s, 4, r->scene_blob.data(), int(r->scene_blob.size()), SQLITE_TRANSIENT);
      sqlite3_bind_blob(s, 5, r->patch_blob.data(), int(r->patch_blob.size()), SQLITE_TRANSIENT);
      sqlite3_bind_blob(s, 6, "oldfactor", 9, SQLITE_STATIC);
      ASSERT_EQ(sqlite3_step(s), SQLITE_DONE);
      sqlite3_finalize(s);
    }
  }
  auto store = OpenOrDie(dir.File("cache.db"));
  for (const SceneRecord* r : {&r1, &r2}) {
    auto got = GetRecord(*store, r->key);
    ASSERT_TRUE(got.ok()) << got.status().ToString();
    EXPECT_EQ(got->scene_blob, r->scene_blob);
    EXPECT_EQ(got->patch_blob, r->patch_blob);
    EXPECT_EQ(got->info.name, r->name);
    EXPECT_EQ(got->info.created_unix_ms, 1000);
    EXPECT_FALSE(got->info.has_factor);  // untrusted v1 factors are a cache miss
  }
  store.reset();
  RawDb raw(dir.File("cache.db"));
  EXPECT_EQ(raw.Int("PRAGMA user_version"), SqliteSceneStore::kSchemaVersion);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM sqlite_schema WHERE name = 'scenes_v1'"), 0);
  EXPECT_EQ(raw.Text("PRAGMA integrity_check"), "ok");
}

// Rewrites a current file the way schema version 5 stored it: resource
// "layout" of a record as its layout half, in the layout columns of its
// scenes row; no resources table; kind-4 streams in a role namespace of
// their own (the unique index on scene_key, role, kind = 4).
// REQUIRES: no record has another resource.
void DowngradeToSchema5(const std::string& path) {
  RawDb raw(path);
  ASSERT_EQ(raw.Int("SELECT count(*) FROM resources WHERE name != 'layout'"), 0);
  ASSERT_EQ(raw.Int("SELECT count(*) FROM streams WHERE resource NOT IN ('', 'layout')"), 0);
  raw.Exec(
      "ALTER TABLE scenes ADD COLUMN layout_bytes INTEGER NOT NULL DEFAULT 0; "
      "ALTER TABLE scenes ADD COLUMN has_layout INTEGER NOT NULL DEFAULT 0; "
      "ALTER TABLE scenes ADD COLUMN layout_format INTEGER NOT NULL DEFAULT 0; "
      "ALTER TABLE scenes ADD COLUMN layout_version INTEGER NOT NULL DEFAULT 0; "
      "ALTER TABLE scenes ADD COLUMN layout_manifest INTEGER NOT NULL DEFAULT 0; "
      "UPDATE scenes SET layout_bytes = r.bytes, has_layout = 1, layout_format = r.format, "
      "layout_version = r.version, layout_manifest = r.manifest FROM resources r "
      "WHERE r.scene_key = scenes.key AND r.name = 'layout'; "
      "DROP TABLE resources; "
      "DROP INDEX streams_by_role; "
      "ALTER TABLE streams DROP COLUMN resource; "
      "CREATE UNIQUE INDEX streams_by_role ON streams(scene_key, role, kind = 4); "
      "PRAGMA user_version = 5;");
}

// Rewrites a current file the way schema version 4 stored it: no layout
// columns, and one role namespace per record (UNIQUE(scene_key, role)).
// REQUIRES: no record has a resource.
void DowngradeToSchema4(const std::string& path) {
  DowngradeToSchema5(path);
  RawDb raw(path);
  ASSERT_EQ(raw.Int("SELECT count(*) FROM streams WHERE kind = 4"), 0);
  raw.Exec(
      "ALTER TABLE scenes DROP COLUMN layout_bytes; "
      "ALTER TABLE scenes DROP COLUMN has_layout; "
      "ALTER TABLE scenes DROP COLUMN layout_format; "
      "ALTER TABLE scenes DROP COLUMN layout_version; "
      "ALTER TABLE scenes DROP COLUMN layout_manifest; "
      "CREATE TABLE streams_v4(id INTEGER PRIMARY KEY, scene_key TEXT NOT NULL, "
      "role TEXT NOT NULL, size_bytes INTEGER NOT NULL, chunk_bytes INTEGER NOT NULL, "
      "num_chunks INTEGER NOT NULL, xxh3 INTEGER NOT NULL, kind INTEGER NOT NULL DEFAULT 0, "
      "UNIQUE(scene_key, role)); "
      "INSERT INTO streams_v4 SELECT id, scene_key, role, size_bytes, chunk_bytes, num_chunks, "
      "xxh3, kind FROM streams; "
      "DROP TABLE streams; "
      "ALTER TABLE streams_v4 RENAME TO streams; "
      "PRAGMA user_version = 4;");
}

// Rewrites a current file the way schema version 3 stored it: the same
// streams, without stream kinds, manifests or factor summaries.
// REQUIRES: its factors were written by record::PutLegacyFactorForTesting
// (the layout of schema 3).
void DowngradeToSchema3(const std::string& path) {
  DowngradeToSchema4(path);
  RawDb raw(path);
  raw.Exec(
      "ALTER TABLE scenes DROP COLUMN factor_format; "
      "ALTER TABLE scenes DROP COLUMN scene_manifest; "
      "ALTER TABLE scenes DROP COLUMN factor_manifest; "
      "ALTER TABLE scenes RENAME COLUMN factor_kind TO scalar; "
      "ALTER TABLE streams DROP COLUMN kind; "
      "PRAGMA user_version = 3;");
}

// Rewrites a current file the way schema version 2 stored it: each stream's
// checksum is the XXH3-64 of its whole blob, and factor metadata records are
// of format 1 (the same layout, holding those checksums).
// REQUIRES: as DowngradeToSchema3.
void DowngradeToSchema2(const std::string& path) {
  DowngradeToSchema3(path);
  RawDb raw(path);
  std::map<int64_t, uint64_t> whole;
  {
    sqlite3_stmt* s = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(raw.get(), "SELECT id FROM streams", -1, &s, nullptr), SQLITE_OK);
    while (sqlite3_step(s) == SQLITE_ROW) whole[sqlite3_column_int64(s, 0)] = XXH3_64bits("", 0);
    sqlite3_finalize(s);
    ASSERT_EQ(
        sqlite3_prepare_v2(raw.get(), "SELECT stream_id, data FROM chunks ORDER BY stream_id, seq",
                           -1, &s, nullptr),
        SQLITE_OK);
    XXH3_state_t* state = XXH3_createState();
    int64_t stream = -1;
    for (bool row = sqlite3_step(s) == SQLITE_ROW;; row = sqlite3_step(s) == SQLITE_ROW) {
      if (!row || sqlite3_column_int64(s, 0) != stream) {
        if (stream >= 0) whole[stream] = XXH3_64bits_digest(state);
        if (!row) break;
        stream = sqlite3_column_int64(s, 0);
        XXH3_64bits_reset(state);
      }
      XXH3_64bits_update(state, sqlite3_column_blob(s, 1),
                         static_cast<std::size_t>(sqlite3_column_bytes(s, 1)));
    }
    XXH3_freeState(state);
    sqlite3_finalize(s);
  }
  // Format-1 metadata: the whole-blob checksums, version 1, a new trailer.
  struct Meta {
    int64_t chunk_rowid, stream_id;
    std::string record;
  };
  std::vector<Meta> metas;
  {
    sqlite3_stmt* s = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(raw.get(),
                                 "SELECT c.rowid, s.id, s.scene_key, c.data FROM chunks c JOIN "
                                 "streams s ON c.stream_id = s.id WHERE s.role = 'factor/meta'",
                                 -1, &s, nullptr),
              SQLITE_OK);
    while (sqlite3_step(s) == SQLITE_ROW) {  // one chunk each: small records
      const std::string key = reinterpret_cast<const char*>(sqlite3_column_text(s, 2));
      auto meta = record::legacy::DecodeFactorMeta(
          std::string_view(static_cast<const char*>(sqlite3_column_blob(s, 3)),
                           static_cast<std::size_t>(sqlite3_column_bytes(s, 3))));
      ASSERT_TRUE(meta.ok()) << meta.status().ToString();
      auto id = [&](const std::string& role) {
        return raw.Int("SELECT id FROM streams WHERE scene_key = '" + key + "' AND role = '" +
                       role + "'");
      };
      for (std::size_t k = 0; k < meta->factors.size(); ++k) {
        meta->factors[k].rfp_xxh3 = whole[id(record::legacy::RfpRole(int(k)))];
        meta->factors[k].coupling_xxh3 = whole[id(record::legacy::CouplingRole(int(k)))];
      }
      std::string record = record::legacy::EncodeFactorMeta(*meta);
      SetMetaVersion(&record, 1);
      metas.push_back({sqlite3_column_int64(s, 0), sqlite3_column_int64(s, 1), std::move(record)});
    }
    sqlite3_finalize(s);
  }
  for (const Meta& m : metas) {
    // One chunk: the blob's hash is the chunk's.
    whole[m.stream_id] = raw.ReplaceChunk(m.chunk_rowid, m.record);
  }
  for (const auto& [id, sum] : whole) {
    raw.Exec("UPDATE streams SET xxh3 = " + std::to_string(std::bit_cast<int64_t>(sum)) +
             " WHERE id = " + std::to_string(id));
  }
  raw.Exec("PRAGMA user_version = 2");
}

// Schema 2 -> 3 -> 4 rewrites the stream checksums and keeps every factor:
// they read back bit-identical, with their responses (the codec reads the
// format-1 metadata records). A damaged metadata record is left for the read
// to find, which drops that factor only.
TEST(SqliteSceneStore, MigratesSchemaVersion2KeepingItsFactors) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const RadiositySystem sys = FabricatedSystem<float>(700, 25, 2, 31);
  const std::vector<EmitterResponse> resp = Responses(700, 2);
  const SceneRecord scene = MakeRecord("keep", 3 << 16, 5000, 31);
  {
    auto store = OpenOrDie(db, Opt(0, 64 << 10));
    ASSERT_TRUE(PutRecord(*store, scene).ok());
    ASSERT_TRUE(record::PutLegacyFactorForTesting(*store, "keep", sys, resp).ok());
    ASSERT_TRUE(PutRecord(*store, MakeRecord("damaged", 10, 10, 32)).ok());
    ASSERT_TRUE(record::PutLegacyFactorForTesting(*store, "damaged",
                                                  FabricatedSystem<double>(50, 0, 1, 32), {})
                    .ok());
  }
  DowngradeToSchema2(db);
  {
    RawDb raw(db);  // one byte of the second record's metadata, its checksums left as they were
    raw.Exec(
        "UPDATE chunks SET data = substr(data, 1, 39) || x'ff' || substr(data, 41) WHERE "
        "stream_id = (SELECT id FROM streams WHERE scene_key = 'damaged' AND role = "
        "'factor/meta')");
  }
  {
    auto store = OpenOrDie(db);
    auto got = GetFactor(*store, "keep");
    ASSERT_TRUE(got.ok()) << got.status().ToString();
    ExpectSame(sys, got->system);
    ASSERT_EQ(got->responses.size(), 2u);
    EXPECT_EQ(got->responses[1].radiosity, resp[1].radiosity);
    auto s = GetRecord(*store, "keep");
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    EXPECT_EQ(s->scene_blob, scene.scene_blob);
    EXPECT_EQ(GetFactor(*store, "damaged").status().code(), StatusCode::kDataLoss);
    EXPECT_TRUE(GetRecord(*store, "damaged").ok());
    EXPECT_FALSE(store->Stat("damaged")->has_factor);
  }
  RawDb raw(db);
  EXPECT_EQ(raw.Int("PRAGMA user_version"), SqliteSceneStore::kSchemaVersion);
  EXPECT_EQ(raw.Text("PRAGMA integrity_check"), "ok");
}

// Schema 3 -> 4 is generic: stream kinds and manifests are made from the
// stream rows and factor halves are marked with the legacy format, which
// the codec reads. Every factor reads back bit-identical, with its
// responses; a factor written afterwards is in the current format.
TEST(SqliteSceneStore, MigratesSchemaVersion3KeepingItsFactorsBitIdentical) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const RadiositySystem three = FabricatedSystem<float>(900, 30, 3, 41);
  const RadiositySystem real = RealSystem(150, Scalar::kDouble, 42);
  const std::vector<EmitterResponse> resp = Responses(900, 3);
  const SceneRecord scene = MakeRecord("three", 3 << 16, 5000, 41);
  {
    auto store = OpenOrDie(db, Opt(0, 64 << 10));
    ASSERT_TRUE(PutRecord(*store, scene).ok());
    ASSERT_TRUE(record::PutLegacyFactorForTesting(*store, "three", three, resp).ok());
    ASSERT_TRUE(PutRecord(*store, MakeRecord("real", 10, 10, 42)).ok());
    ASSERT_TRUE(record::PutLegacyFactorForTesting(*store, "real", real, {}).ok());
    ASSERT_TRUE(PutRecord(*store, MakeRecord("queued", 10, 10, 43)).ok());
  }
  DowngradeToSchema3(db);
  EXPECT_EQ(RawDb(db).Int("PRAGMA user_version"), 3);
  {
    auto store = OpenOrDie(db);
    auto info = store->Stat("three");
    ASSERT_TRUE(info.ok()) << info.status().ToString();
    EXPECT_EQ(info->factor_format, SqliteSceneStore::kLegacyFactorFormat);
    EXPECT_EQ(info->num_patches, 900);
    auto got = GetFactor(*store, "three");
    ASSERT_TRUE(got.ok()) << got.status().ToString();
    ExpectSame(three, got->system);
    ASSERT_EQ(got->responses.size(), 3u);
    for (std::size_t g = 0; g < 3; ++g) {
      EXPECT_EQ(got->responses[g].name, resp[g].name);
      EXPECT_EQ(got->responses[g].radiosity, resp[g].radiosity);
    }
    auto r = GetFactor(*store, "real");
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ExpectSame(real, r->system);
    EXPECT_EQ(record::ScalarOf(*store->Stat("real")), Scalar::kDouble);
    auto s = GetRecord(*store, "three");
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    EXPECT_EQ(s->scene_blob, scene.scene_blob);
    EXPECT_EQ(s->patch_blob, scene.patch_blob);
    EXPECT_FALSE(store->Stat("queued")->has_factor);
    EXPECT_TRUE(GetRecord(*store, "queued").ok());
    // Refactored now: the current format replaces the legacy one.
    ASSERT_TRUE(PutFactor(*store, "real", real, {}).ok());
    EXPECT_EQ(store->Stat("real")->factor_format, record::kFactorFormat);
    r = GetFactor(*store, "real");
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ExpectSame(real, r->system);
    EXPECT_TRUE(store->QuarantineLog()->empty());
  }
  RawDb raw(db);
  EXPECT_EQ(raw.Int("PRAGMA user_version"), SqliteSceneStore::kSchemaVersion);
  EXPECT_EQ(raw.Text("PRAGMA integrity_check"), "ok");
}

// Schema 4 -> 5 -> 6 adds the layout half, then resources: every scene,
// factor and response of a schema-4 file reads back as it was, no record
// has a resource, and one can then be stored, in its own role namespace.
TEST(SqliteSceneStore, MigratesSchemaVersion4KeepingEverythingThenAcceptsALayout) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const RadiositySystem sys = FabricatedSystem<float>(900, 30, 2, 45);
  const std::vector<EmitterResponse> resp = Responses(900, 2);
  const SceneRecord scene = MakeRecord("four", 3 << 16, 5000, 45);
  {
    auto store = OpenOrDie(db, Opt(0, 64 << 10));
    ASSERT_TRUE(PutRecord(*store, scene).ok());
    ASSERT_TRUE(PutFactor(*store, "four", sys, resp).ok());
    ASSERT_TRUE(PutRecord(*store, MakeRecord("queued", 10, 10, 46)).ok());
  }
  DowngradeToSchema4(db);
  EXPECT_EQ(RawDb(db).Int("PRAGMA user_version"), 4);
  {
    auto store = OpenOrDie(db);
    auto got = GetFactor(*store, "four");
    ASSERT_TRUE(got.ok()) << got.status().ToString();
    ExpectSame(sys, got->system);
    ASSERT_EQ(got->responses.size(), 2u);
    EXPECT_EQ(got->responses[1].radiosity, resp[1].radiosity);
    auto s = GetRecord(*store, "four");
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    EXPECT_EQ(s->scene_blob, scene.scene_blob);
    EXPECT_EQ(s->patch_blob, scene.patch_blob);
    EXPECT_TRUE(s->info.resources.empty());
    EXPECT_EQ(s->info.resource_bytes, 0);
    EXPECT_TRUE(GetRecord(*store, "queued").ok());
    EXPECT_EQ(store->GetResource("four", "layout").status().code(), StatusCode::kNotFound);
    // "scene" is also a role of the scene half: a resource has its own.
    const std::string layout(70'000, 'L');
    const StreamRef streams[] = {StreamOf("scene", StreamKind::kResource, layout)};
    ASSERT_TRUE(store->PutResource("four", "layout", {1, 7}, streams).ok());
    auto l = store->GetResource("four", "layout");
    ASSERT_TRUE(l.ok()) << l.status().ToString();
    EXPECT_EQ(l->streams.at("scene"), layout);
    EXPECT_EQ(l->summary.version, 7u);
    EXPECT_EQ(GetRecord(*store, "four")->scene_blob, scene.scene_blob);
    EXPECT_TRUE(GetFactor(*store, "four").ok());
    EXPECT_TRUE(store->QuarantineLog()->empty());
  }
  RawDb raw(db);
  EXPECT_EQ(raw.Int("PRAGMA user_version"), SqliteSceneStore::kSchemaVersion);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM sqlite_schema WHERE name = 'streams_by_role'"), 1);
  EXPECT_EQ(raw.Text("PRAGMA integrity_check"), "ok");
}

// The tables and indexes of a file, column by column in order, to compare a
// migrated file with a new one.
std::string SchemaOf(const std::string& path) {
  RawDb raw(path);
  return raw.Text(
      "SELECT group_concat(x, ' | ') FROM (SELECT m.type || ' ' || m.name || ': ' || "
      "(SELECT group_concat(p.name || ' ' || p.type || ' ' || p.\"notnull\" || ' ' || "
      "coalesce(p.dflt_value, '-') || ' ' || p.pk, ', ') FROM pragma_table_info(m.name) p) AS x "
      "FROM sqlite_schema m WHERE m.type = 'table' UNION ALL SELECT 'index ' || m.name || ' ' || "
      "coalesce(m.sql, '') FROM sqlite_schema m WHERE m.type = 'index' ORDER BY 1)");
}

// Schema 5 -> 6 moves every layout half into resource "layout" in place:
// the same stream rows (ids, checksums, chunks), the same summary, bytes
// and manifest, so it reads back bit-identically, and nothing else changes.
// The migrated file has the tables of a new one.
TEST(SqliteSceneStore, MigratesSchemaVersion5KeepingItsLayoutBitIdentical) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const RadiositySystem sys = FabricatedSystem<float>(900, 30, 2, 47);
  const std::vector<EmitterResponse> resp = Responses(900, 2);
  const SceneRecord scene = MakeRecord("five", 3 << 16, 5000, 47);
  const Resource layout = [] {
    Resource r = MakeResource("layout", 0xfedcba9876543210ull, 3, 150'000, 47);
    r.streams["scene"] = "a role of the scene half too: the layout half had its own namespace";
    return r;
  }();
  const Resource other = MakeResource("layout", 2, 0, 10, 48);
  {
    auto store = OpenOrDie(db, Opt(0, 64 << 10));
    ASSERT_TRUE(PutRecord(*store, scene).ok());
    ASSERT_TRUE(PutFactor(*store, "five", sys, resp).ok());
    ASSERT_TRUE(layout.Put(*store, "five").ok());
    ASSERT_TRUE(PutRecord(*store, MakeRecord("small", 10, 10, 48)).ok());
    ASSERT_TRUE(other.Put(*store, "small").ok());
    ASSERT_TRUE(PutRecord(*store, MakeRecord("queued", 10, 10, 49)).ok());
  }
  const std::string stream_rows_query =
      "SELECT group_concat(id || ' ' || scene_key || ' ' || role || ' ' || kind || ' ' || xxh3, "
      "', ') FROM (SELECT * FROM streams ORDER BY id)";
  const std::string chunk_rows_query =
      "SELECT group_concat(rowid || ' ' || stream_id || ' ' || seq || ' ' || xxh3, ', ') FROM "
      "(SELECT rowid, * FROM chunks ORDER BY rowid)";
  DowngradeToSchema5(db);
  std::string streams_v5, chunks_v5;
  int64_t manifest_v5 = 0;
  {
    RawDb raw(db);
    EXPECT_EQ(raw.Int("PRAGMA user_version"), 5);
    EXPECT_EQ(raw.Int("SELECT count(*) FROM scenes WHERE has_layout != 0"), 2);
    EXPECT_EQ(raw.Int("SELECT layout_version FROM scenes WHERE key = 'five'"),
              std::bit_cast<int64_t>(layout.summary.version));
    manifest_v5 = raw.Int("SELECT layout_manifest FROM scenes WHERE key = 'five'");
    streams_v5 = raw.Text(stream_rows_query);
    chunks_v5 = raw.Text(chunk_rows_query);
  }
  {
    auto store = OpenOrDie(db);
    ExpectResource(*store, "five", layout);
    ExpectResource(*store, "small", other);
    auto info = store->Stat("five");
    ASSERT_TRUE(info.ok()) << info.status().ToString();
    ASSERT_EQ(info->resources.size(), 1u);
    EXPECT_EQ(info->resource_bytes, layout.bytes());
    EXPECT_EQ(info->total_bytes(),
              (3 << 16) + 5000 + info->factor_bytes + info->response_bytes + layout.bytes());
    EXPECT_TRUE(store->Stat("queued")->resources.empty());
    auto got = GetFactor(*store, "five");
    ASSERT_TRUE(got.ok()) << got.status().ToString();
    ExpectSame(sys, got->system);
    ASSERT_EQ(got->responses.size(), 2u);
    EXPECT_EQ(got->responses[1].radiosity, resp[1].radiosity);
    auto s = GetRecord(*store, "five");
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    EXPECT_EQ(s->scene_blob, scene.scene_blob);
    EXPECT_EQ(s->patch_blob, scene.patch_blob);
    EXPECT_TRUE(store->QuarantineLog()->empty());
  }
  {
    RawDb raw(db);
    EXPECT_EQ(raw.Int("PRAGMA user_version"), SqliteSceneStore::kSchemaVersion);
    EXPECT_EQ(raw.Text("PRAGMA integrity_check"), "ok");
    // The same rows, untouched; only the resource column is new.
    EXPECT_EQ(raw.Text(stream_rows_query), streams_v5);
    EXPECT_EQ(raw.Text(chunk_rows_query), chunks_v5);
    EXPECT_EQ(raw.Int("SELECT count(*) FROM streams WHERE kind = 4 AND resource != 'layout'"), 0);
    EXPECT_EQ(raw.Int("SELECT count(*) FROM streams WHERE kind != 4 AND resource != ''"), 0);
    EXPECT_EQ(raw.Int("SELECT manifest FROM resources WHERE scene_key = 'five'"), manifest_v5);
    EXPECT_EQ(raw.Int("SELECT count(*) FROM pragma_table_info('scenes') WHERE name LIKE "
                      "'%layout%'"),
              0);
  }
  {
    TempDir fresh;
    { auto store = OpenOrDie(fresh.File("cache.db")); }
    const std::string want = SchemaOf(fresh.File("cache.db"));
    EXPECT_NE(want.find("table resources: scene_key TEXT 1"), std::string::npos) << want;
    EXPECT_NE(want.find("resource TEXT 1 '' 0"), std::string::npos) << want;
    EXPECT_EQ(SchemaOf(db), want);
  }
  // And it goes on: a second resource beside the migrated layout.
  auto store = OpenOrDie(db);
  const Resource calc = MakeResource("calc/desk", 1, 1, 1000, 49);
  ASSERT_TRUE(calc.Put(*store, "five").ok());
  ExpectResource(*store, "five", layout);
  ExpectResource(*store, "five", calc);
}

// Two streams of the same size swapped (each with its own intact checksums)
// and a stream dropped: the manifest notices both, the factor is dropped.
TEST(SqliteSceneStore, SwappedOrDroppedFactorStreamIsDataLoss) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  auto store = OpenOrDie(db);
  const RadiositySystem sys = FabricatedSystem<float>(300, 20, 2, 51);
  for (const char* key : {"swapped", "dropped"}) {
    ASSERT_TRUE(PutRecord(*store, MakeRecord(key, 10, 10, 51)).ok());
    ASSERT_TRUE(PutFactor(*store, key, sys, Responses(300, 1)).ok());
  }
  {
    RawDb raw(db);
    // Three steps: (scene_key, role) is unique after every row of an UPDATE.
    const std::string where = " WHERE scene_key = 'swapped' AND role = ";
    raw.Exec("UPDATE streams SET role = 'tmp'" + where + "'factor/0/rfp'");
    raw.Exec("UPDATE streams SET role = 'factor/0/rfp'" + where + "'factor/1/rfp'");
    raw.Exec("UPDATE streams SET role = 'factor/1/rfp'" + where + "'tmp'");
    raw.Exec(
        "DELETE FROM chunks WHERE stream_id = (SELECT id FROM streams WHERE scene_key = "
        "'dropped' AND role = 'responses'); DELETE FROM streams WHERE scene_key = 'dropped' "
        "AND role = 'responses'");
  }
  for (const char* key : {"swapped", "dropped"}) {
    auto got = GetFactor(*store, key);
    EXPECT_EQ(got.status().code(), StatusCode::kDataLoss) << key << ": " << got.status().ToString();
    EXPECT_FALSE(store->Stat(key)->has_factor) << key;
    EXPECT_TRUE(GetRecord(*store, key).ok()) << key;
  }
  auto log = store->QuarantineLog();
  ASSERT_TRUE(log.ok());
  ASSERT_EQ(log->size(), 2u);
  EXPECT_NE((*log)[0].reason.find("manifest"), std::string::npos) << (*log)[0].reason;
}

// Streams that storage reads back intact but that are no consistent factor
// (here: metadata that does not parse) are dropped by the codec through
// DropFactor, with the reason in the quarantine log: never served, recomputed.
TEST(SqliteSceneStore, IntactButInconsistentFactorIsDroppedWithItsReason) {
  TempDir dir;
  auto store = OpenOrDie(dir.File("cache.db"));
  ASSERT_TRUE(PutRecord(*store, MakeRecord("bad", 10, 10, 61)).ok());
  std::string meta("RLFACTOR", 8);
  const uint32_t version = record::kFactorFormat;
  meta.append(reinterpret_cast<const char*>(&version), 4).append("\xff\xff\xff garbage");
  const StreamRef streams[] = {StreamOf("factor/meta", StreamKind::kFactor, meta)};
  ASSERT_TRUE(store->PutFactor("bad", {record::kFactorFormat, 10, 1}, streams).ok());
  auto got = GetFactor(*store, "bad");
  EXPECT_EQ(got.status().code(), StatusCode::kDataLoss) << got.status().ToString();
  EXPECT_FALSE(store->Stat("bad")->has_factor);
  EXPECT_TRUE(GetRecord(*store, "bad").ok());
  auto log = store->QuarantineLog();
  ASSERT_TRUE(log.ok());
  ASSERT_EQ(log->size(), 1u);
  EXPECT_NE((*log)[0].reason.find("metadata"), std::string::npos) << (*log)[0].reason;
}

std::string ReadFile(const std::string& path) {
  std::string out;
  if (FILE* f = std::fopen(path.c_str(), "rb")) {
    char buf[1 << 16];
    for (std::size_t got; (got = std::fread(buf, 1, sizeof buf, f)) > 0;) out.append(buf, got);
    std::fclose(f);
  }
  return out;
}

TEST(SqliteSceneStore, FlippedByteInAFactorChunkIsDataLossAndDropsTheFactor) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const RadiositySystem sys = FabricatedSystem<float>(1500, 0, 1, 10);  // 4.5 MB, 5 chunks
  {
    auto store = OpenOrDie(db);
    ASSERT_TRUE(PutRecord(*store, MakeRecord("victim", 100, 100, 10)).ok());
    ASSERT_TRUE(PutFactor(*store, "victim", sys, {}).ok());
  }  // the last close checkpoints the WAL into the main file
  // Find bytes of chunk 2 of the RFP array in the file and flip one of them,
  // as a bad sector would; SQLite itself has no checksum to notice.
  // The bytes 128 KiB into chunk 2 sit in an overflow page (a chunk's first
  // ~8 KiB live in its b-tree leaf cell, and stale copies of leaf cells can
  // remain in free pages); overflow pages are never moved or copied.
  std::string file = ReadFile(db);
  const char* rfp = reinterpret_cast<const char*>(sys.float_systems()->at(0).factor.data().data());
  const std::string_view pattern(rfp + (2u << 20) + (128u << 10), 64);
  const std::size_t at = file.find(pattern);
  ASSERT_NE(at, std::string::npos);
  ASSERT_EQ(file.find(pattern, at + 1), std::string::npos);  // the only copy
  {
    std::fstream f(db, std::ios::binary | std::ios::in | std::ios::out);
    f.seekp(std::streamoff(at + 10));
    f.put(static_cast<char>(file[at + 10] ^ 0x01));
  }
  auto store = OpenOrDie(db);
  auto got = GetFactor(*store, "victim");
  EXPECT_EQ(got.status().code(), StatusCode::kDataLoss) << got.status().ToString();
  EXPECT_FALSE(got.ok());  // no data
  // Quarantined: the factor is gone (a miss, to be recomputed), the scene stays.
  EXPECT_EQ(GetFactor(*store, "victim").status().code(), StatusCode::kNotFound);
  EXPECT_FALSE(store->Stat("victim")->has_factor);
  EXPECT_TRUE(GetRecord(*store, "victim").ok());
  auto log = store->QuarantineLog();
  ASSERT_TRUE(log.ok());
  ASSERT_EQ(log->size(), 1u);
  EXPECT_EQ((*log)[0].key, "victim");
  EXPECT_NE((*log)[0].reason.find("checksum"), std::string::npos) << (*log)[0].reason;
  // A recomputed factor can be stored again.
  EXPECT_TRUE(PutFactor(*store, "victim", sys, {}).ok());
  EXPECT_TRUE(GetFactor(*store, "victim").ok());
}

// A factor written by a future binary (another format version, checksums
// intact) is a cache miss: NOT_FOUND, dropped, the scene kept.
TEST(SqliteSceneStore, FactorOfAnotherFormatVersionIsACacheMiss) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  auto store = OpenOrDie(db);
  ASSERT_TRUE(PutRecord(*store, MakeRecord("v", 10, 10, 15)).ok());
  ASSERT_TRUE(PutFactor(*store, "v", FabricatedSystem<float>(300, 3, 1, 15), {}).ok());
  {
    RawDb raw(db);
    sqlite3_stmt* s = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(raw.get(),
                                 "SELECT c.rowid, c.data FROM chunks c JOIN streams s ON "
                                 "c.stream_id = s.id WHERE s.role = 'factor/meta'",
                                 -1, &s, nullptr),
              SQLITE_OK);
    ASSERT_EQ(sqlite3_step(s), SQLITE_ROW);
    const int64_t rowid = sqlite3_column_int64(s, 0);
    std::string meta(static_cast<const char*>(sqlite3_column_blob(s, 1)),
                     static_cast<std::size_t>(sqlite3_column_bytes(s, 1)));
    ASSERT_EQ(sqlite3_step(s), SQLITE_DONE);  // one chunk
    sqlite3_finalize(s);
    ASSERT_EQ(meta.substr(0, 8), "RLFACTOR");
    SetMetaVersion(&meta, 99);
    const uint64_t chunk_sum = raw.ReplaceChunk(rowid, meta);
    const int64_t stream_sum =
        std::bit_cast<int64_t>(internal::StreamChecksum(std::span(&chunk_sum, 1)));
    raw.Exec("UPDATE streams SET xxh3 = " + std::to_string(stream_sum) +
             " WHERE role = 'factor/meta'");
    SetFactorManifest(raw, "v");  // consistent throughout, as a future binary wrote it
  }
  auto got = GetFactor(*store, "v");
  EXPECT_EQ(got.status().code(), StatusCode::kNotFound) << got.status().ToString();
  EXPECT_NE(got.status().message().find("format"), std::string::npos) << got.status().ToString();
  EXPECT_FALSE(store->Stat("v")->has_factor);
  EXPECT_TRUE(GetRecord(*store, "v").ok());
}

TEST(SqliteSceneStore, DamagedSceneBlobIsDataLossAndDropsTheRecord) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  auto store = OpenOrDie(db);
  ASSERT_TRUE(PutRecord(*store, MakeRecord("s1", 3000, 10, 11)).ok());
  {
    RawDb raw(db);  // overwrite one byte in place, leaving the checksum as it was
    raw.Exec(
        "UPDATE chunks SET data = substr(data, 1, 99) || x'00' || substr(data, 101) "
        "WHERE stream_id = (SELECT id FROM streams WHERE role = 'scene')");
  }
  auto got = GetRecord(*store, "s1");
  EXPECT_EQ(got.status().code(), StatusCode::kDataLoss) << got.status().ToString();
  EXPECT_EQ(store->Stat("s1").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(*store->TotalBytes(), 0);
}

TEST(SqliteSceneStore, TruncatedChunkIsDataLoss) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  auto store = OpenOrDie(db, Opt(0, 4096));
  ASSERT_TRUE(PutRecord(*store, MakeRecord("t", 10, 10, 12)).ok());
  ASSERT_TRUE(PutFactor(*store, "t", FabricatedSystem<float>(200, 5, 1, 12), {}).ok());
  {
    RawDb raw(db);
    raw.Exec(
        "DELETE FROM chunks WHERE seq = 3 AND stream_id = "
        "(SELECT id FROM streams WHERE role = 'factor/0/rfp')");
  }
  EXPECT_EQ(GetFactor(*store, "t").status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(GetFactor(*store, "t").status().code(), StatusCode::kNotFound);
}

TEST(SqliteSceneStore, DiskFullIsResourceExhaustedAndKeepsOlderData) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const RadiositySystem a = FabricatedSystem<float>(2100, 0, 1, 13);  // 8.8 MB
  const RadiositySystem b = FabricatedSystem<float>(2500, 0, 1, 14);  // 12.5 MB
  auto store = OpenOrDie(db, Opt(0, 1 << 20, 20 << 20));
  ASSERT_TRUE(PutRecord(*store, MakeRecord("a", 1000, 1000, 13)).ok());
  ASSERT_TRUE(PutFactor(*store, "a", a, {}).ok());
  ASSERT_TRUE(PutRecord(*store, MakeRecord("b", 1000, 1000, 14)).ok());
  const Status full = PutFactor(*store, "b", b, {});
  EXPECT_EQ(full.code(), StatusCode::kResourceExhausted) << full.ToString();
  // Older data intact, the failed factor absent, the file consistent.
  auto got = GetFactor(*store, "a");
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ExpectSame(a, got->system);
  EXPECT_FALSE(store->Stat("b")->has_factor);
  EXPECT_EQ(RawDb(db).Text("PRAGMA integrity_check"), "ok");
  // Once space is freed, the same write succeeds.
  ASSERT_TRUE(store->Delete("a").ok());
  const Status retry = PutFactor(*store, "b", b, {});
  ASSERT_TRUE(retry.ok()) << retry.ToString();
  got = GetFactor(*store, "b");
  ASSERT_TRUE(got.ok());
  ExpectSame(b, got->system);
}

TEST(SqliteSceneStore, EvictsLeastRecentlyUsedUnderTheBudget) {
  TempDir dir;
  auto store = OpenOrDie(dir.File("cache.db"), Opt(350'000));
  for (const char* k : {"a", "b", "c"}) {
    ASSERT_TRUE(PutRecord(*store, MakeRecord(k, 50'000, 50'000, 1)).ok());
  }
  ASSERT_TRUE(GetRecord(*store, "a").ok());  // a is now the most recently used
  ASSERT_TRUE(PutRecord(*store, MakeRecord("d", 50'000, 50'000, 1)).ok());
  EXPECT_EQ(store->Stat("b").status().code(), StatusCode::kNotFound);  // evicted first
  ASSERT_TRUE(PutRecord(*store, MakeRecord("e", 50'000, 50'000, 1)).ok());
  EXPECT_EQ(store->Stat("c").status().code(), StatusCode::kNotFound);
  std::vector<std::string> keys;
  const auto list = store->List();
  ASSERT_TRUE(list.ok());
  for (const SceneInfo& i : *list) keys.push_back(i.key);
  EXPECT_EQ(keys, (std::vector<std::string>{"e", "d", "a"}));
  EXPECT_LE(*store->TotalBytes(), 350'000);
  // A factor that pushes past the budget evicts too, never its own scene.
  ASSERT_TRUE(PutFactor(*store, "a", FabricatedSystem<float>(250, 0, 1, 1), {}).ok());  // ~126 KB
  EXPECT_TRUE(store->Stat("a").ok());
  EXPECT_LE(*store->TotalBytes(), 350'000);
  EXPECT_EQ(store->List()->size(), 2u);
  // A record larger than the whole budget is refused.
  EXPECT_EQ(PutRecord(*store, MakeRecord("huge", 400'000, 1, 1)).code(),
            StatusCode::kResourceExhausted);
}

TEST(SqliteSceneStore, LastUsedOrderSurvivesReopen) {
  TempDir dir;
  {
    auto store = OpenOrDie(dir.File("cache.db"));
    for (const char* k : {"a", "b", "c"}) {
      ASSERT_TRUE(PutRecord(*store, MakeRecord(k, 1, 1, 1)).ok());
    }
    ASSERT_TRUE(GetRecord(*store, "a").ok());  // recorded in memory, written on close
  }
  auto store = OpenOrDie(dir.File("cache.db"), Opt(6));
  ASSERT_TRUE(PutRecord(*store, MakeRecord("d", 1, 1, 1)).ok());
  EXPECT_EQ(store->Stat("b").status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(store->Stat("a").ok());
}

// Runs a callback the first time a chunk of `role` is read or written.
class OnceHooks : public StoreHooks {
 public:
  std::string role;
  std::function<void()> on_read, on_write;
  void AfterChunkRead(std::string_view, std::string_view r, int64_t seq) override {
    if (on_read && r == role && seq == 1) std::exchange(on_read, nullptr)();
  }
  void AfterChunkWritten(std::string_view, std::string_view r, int64_t seq) override {
    if (on_write && r == role && seq == 2) std::exchange(on_write, nullptr)();
  }
};

TEST(SqliteSceneStore, RecordBeingReadIsNotEvicted) {
  TempDir dir;
  OnceHooks hooks;
  hooks.role = "scene";
  auto store = OpenOrDie(dir.File("cache.db"), Opt(300'000, 16 << 10, 0, &hooks));
  for (const char* k : {"a", "b", "c"}) {
    ASSERT_TRUE(PutRecord(*store, MakeRecord(k, 50'000, 50'000, 1)).ok());
  }
  Status put;
  hooks.on_read = [&] { put = PutRecord(*store, MakeRecord("d", 50'000, 50'000, 1)); };
  auto a = GetRecord(*store, "a");  // a is the LRU record, but pinned while it is read
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(a->scene_blob, MakeRecord("a", 50'000, 50'000, 1).scene_blob);
  ASSERT_TRUE(put.ok()) << put.ToString();
  EXPECT_TRUE(store->Stat("a").ok());
  EXPECT_EQ(store->Stat("b").status().code(), StatusCode::kNotFound);
}

TEST(SqliteSceneStore, ReadersDuringAWriteSeeTheOldOrTheNewFactorNeverAMix) {
  TempDir dir;
  OnceHooks hooks;
  hooks.role = "factor/0/rfp";
  Options o = Opt(0, 64 << 10, 0, &hooks);
  o.read_threads = 3;  // the RFP stream has 20 chunks: read in parallel
  auto store = OpenOrDie(dir.File("cache.db"), o);
  const RadiositySystem v1 = FabricatedSystem<float>(800, 20, 1, 21);
  const RadiositySystem v2 = FabricatedSystem<float>(800, 20, 1, 22);
  const uint64_t f1 = SystemFingerprint(v1), f2 = SystemFingerprint(v2);
  ASSERT_TRUE(PutRecord(*store, MakeRecord("k", 10, 10, 1)).ok());
  ASSERT_TRUE(PutFactor(*store, "k", v1, {}).ok());

  // Deterministic: in the middle of writing v2, a read sees all of v1.
  uint64_t mid = 0;
  hooks.on_write = [&] {
    auto got = GetFactor(*store, "k");
    ASSERT_TRUE(got.ok()) << got.status().ToString();
    mid = SystemFingerprint(got->system);
  };
  // And racing readers on other threads see one version or the other.
  std::atomic<bool> stop{false};
  std::atomic<int> reads{0}, bad{0};
  std::vector<std::thread> readers;
  for (int t = 0; t < 3; ++t) {
    readers.emplace_back([&] {
      while (!stop.load()) {
        auto got = GetFactor(*store, "k");
        if (!got.ok()) {
          ++bad;
          continue;
        }
        const uint64_t f = SystemFingerprint(got->system);
        if (f != f1 && f != f2) ++bad;
        ++reads;
      }
    });
  }
  ASSERT_TRUE(PutFactor(*store, "k", v2, {}).ok());
  ASSERT_TRUE(PutFactor(*store, "k", v1, {}).ok());
  ASSERT_TRUE(PutFactor(*store, "k", v2, {}).ok());
  while (reads.load() < 6) std::this_thread::yield();
  stop = true;
  for (auto& t : readers) t.join();
  EXPECT_EQ(mid, f1);
  EXPECT_EQ(bad.load(), 0);
  EXPECT_EQ(SystemFingerprint(GetFactor(*store, "k")->system), f2);
}

// --- Resource halves ------------------------------------------------------

TEST(SqliteSceneStore, ResourceRoundTripsAndIsReplacedAsAWhole) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  auto store = OpenOrDie(db, Opt(0, 64 << 10));
  const SceneRecord scene = MakeRecord("lit", 5000, 7000, 60);
  ASSERT_TRUE(PutRecord(*store, scene).ok());
  const Resource v1 = MakeResource("layout", 1, 3, 200'000, 60);  // 4 streams of 4 chunks each
  ASSERT_TRUE(v1.Put(*store, "lit").ok());
  ExpectResource(*store, "lit", v1);
  auto info = store->Stat("lit");
  ASSERT_TRUE(info.ok());
  ASSERT_EQ(info->resources.size(), 1u);
  EXPECT_EQ(info->resources[0].name, "layout");
  EXPECT_EQ(info->resources[0].summary.version, 1u);
  EXPECT_EQ(info->resources[0].summary.format_version, 3u);
  EXPECT_EQ(info->resources[0].bytes, v1.bytes());
  EXPECT_EQ(info->resource_bytes, v1.bytes());
  EXPECT_EQ(info->total_bytes(), 12'000 + v1.bytes());
  EXPECT_EQ(*store->TotalBytes(), info->total_bytes());
  EXPECT_NE(info->ToString().find("layout version 1"), std::string::npos) << info->ToString();

  // Replaced as a whole: a stream of v1 that v2 lacks is gone with its chunks.
  Resource v2 = MakeResource("layout", 0xfedcba9876543210ull, 1, 90'000, 61);  // all 64 bits
  v2.streams["scene"] = "a role of the scene half too";
  ASSERT_TRUE(v2.Put(*store, "lit").ok());
  ExpectResource(*store, "lit", v2);
  auto list = store->List();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 1u);
  ASSERT_EQ((*list)[0].resources.size(), 1u);
  EXPECT_EQ((*list)[0].resources[0].summary.version, 0xfedcba9876543210ull);
  EXPECT_EQ((*list)[0].resource_bytes, v2.bytes());
  {
    RawDb raw(db);
    EXPECT_EQ(raw.Int("SELECT count(*) FROM streams WHERE kind = 4"), 3);
    EXPECT_EQ(raw.Int("SELECT count(*) FROM chunks WHERE stream_id NOT IN "
                      "(SELECT id FROM streams)"),
              0);
  }
  auto s = GetRecord(*store, "lit");  // the scene half is untouched
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->scene_blob, scene.scene_blob);
  EXPECT_EQ(s->patch_blob, scene.patch_blob);

  // Survives a reopen; an empty resource is a resource.
  store.reset();
  store = OpenOrDie(db);
  ExpectResource(*store, "lit", v2);
  Resource empty;
  empty.name = "layout";
  empty.summary = {3, 9};
  ASSERT_TRUE(empty.Put(*store, "lit").ok());
  ExpectResource(*store, "lit", empty);
  EXPECT_EQ(store->Stat("lit")->resources.size(), 1u);
  EXPECT_EQ(*store->TotalBytes(), 12'000);
}

// Two resources of one record: written, listed and read separately; one is
// replaced or deleted without its neighbour's rows being touched. Roles
// repeat across them (each has "layout" and "response/0").
TEST(SqliteSceneStore, ResourcesOfARecordAreIndependent) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  auto store = OpenOrDie(db, Opt(0, 16 << 10));
  ASSERT_TRUE(PutRecord(*store, MakeRecord("k", 1000, 1000, 71)).ok());
  const Resource layout = MakeResource("layout", 4, 1, 40'000, 71);
  const Resource desk = MakeResource("calc/desk:1", 1, 1, 50'000, 72);
  ASSERT_TRUE(layout.Put(*store, "k").ok());
  ASSERT_TRUE(desk.Put(*store, "k").ok());
  EXPECT_EQ(ResourceNames(*store, "k"), (std::vector<std::string>{"calc/desk:1", "layout"}));
  ExpectResource(*store, "k", layout);
  ExpectResource(*store, "k", desk);
  auto info = store->Stat("k");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->resource_bytes, layout.bytes() + desk.bytes());
  EXPECT_EQ(*store->TotalBytes(), 2000 + layout.bytes() + desk.bytes());
  auto list = store->List();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 1u);
  ASSERT_EQ((*list)[0].resources.size(), 2u);
  EXPECT_EQ((*list)[0].resources[0].name, "calc/desk:1");
  EXPECT_EQ((*list)[0].resources[1].bytes, layout.bytes());
  ASSERT_NE(FindResource(*info, "layout"), nullptr);
  EXPECT_EQ(FindResource(*info, "calc/desk"), nullptr);

  // desk's stream and chunk rows, which neither replacing nor deleting the
  // layout may touch.
  const std::string desk_rows =
      "SELECT group_concat(s.id || ' ' || c.rowid || ' ' || c.xxh3, ', ') FROM streams s JOIN "
      "chunks c ON c.stream_id = s.id WHERE s.resource = 'calc/desk:1' ORDER BY c.rowid";
  const std::string before = RawDb(db).Text(desk_rows);
  EXPECT_FALSE(before.empty());
  const Resource layout2 = MakeResource("layout", 5, 2, 30'000, 73);
  ASSERT_TRUE(layout2.Put(*store, "k").ok());
  ExpectResource(*store, "k", layout2);
  ExpectResource(*store, "k", desk);
  EXPECT_EQ(RawDb(db).Text(desk_rows), before);

  // Deleting one (the user's removal: not a quarantine) keeps the other.
  ASSERT_TRUE(store->DeleteResource("k", "layout").ok());
  EXPECT_EQ(store->GetResource("k", "layout").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store->DeleteResource("k", "layout").code(), StatusCode::kNotFound);
  EXPECT_EQ(ResourceNames(*store, "k"), (std::vector<std::string>{"calc/desk:1"}));
  ExpectResource(*store, "k", desk);
  EXPECT_EQ(RawDb(db).Text(desk_rows), before);
  EXPECT_EQ(*store->TotalBytes(), 2000 + desk.bytes());
  EXPECT_TRUE(store->QuarantineLog()->empty());
  EXPECT_EQ(RawDb(db).Int("SELECT count(*) FROM streams WHERE resource = 'layout'"), 0);
  EXPECT_EQ(RawDb(db).Int("SELECT count(*) FROM chunks WHERE stream_id NOT IN "
                          "(SELECT id FROM streams)"),
            0);
  ASSERT_TRUE(store->DeleteResource("k", "calc/desk:1").ok());
  EXPECT_TRUE(ResourceNames(*store, "k").empty());
  EXPECT_EQ(*store->TotalBytes(), 2000);
  EXPECT_TRUE(GetRecord(*store, "k").ok());
}

TEST(SqliteSceneStore, ResourceNotFoundAndInvalidArguments) {
  TempDir dir;
  auto store = OpenOrDie(dir.File("cache.db"));
  const Resource l = MakeResource("layout", 1, 1, 100, 62);
  EXPECT_EQ(l.Put(*store, "nobody").code(), StatusCode::kNotFound);
  EXPECT_EQ(store->GetResource("nobody", "layout").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store->DropResource("nobody", "layout", DataLossError("x")).code(),
            StatusCode::kNotFound);
  EXPECT_EQ(store->DeleteResource("nobody", "layout").code(), StatusCode::kNotFound);
  EXPECT_EQ(store->ListResources("nobody").status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(PutRecord(*store, MakeRecord("k", 10, 10, 62)).ok());
  EXPECT_EQ(store->GetResource("k", "layout").status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(store->DropResource("k", "layout", DataLossError("x")).ok());  // none to drop
  EXPECT_EQ(store->DeleteResource("k", "layout").code(), StatusCode::kNotFound);
  EXPECT_TRUE(ResourceNames(*store, "k").empty());
  EXPECT_TRUE(store->Stat("k").ok());

  auto put = [&](std::initializer_list<StreamRef> streams) {
    return store->PutResource("k", "layout", {1, 1}, std::span(streams.begin(), streams.size()));
  };
  EXPECT_EQ(put({StreamOf("layout", StreamKind::kScene, "x")}).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(put({StreamOf("layout", StreamKind::kResponses, "x")}).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(put({StreamOf("layout", StreamKind::kResource, "x"),
                 StreamOf("layout", StreamKind::kResource, "y")})
                .code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(put({StreamOf("bad role", StreamKind::kResource, "x")}).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(put({StreamOf("", StreamKind::kResource, "x")}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(put({StreamOf("x", static_cast<StreamKind>(5), "x")}).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store->PutResource("bad key", "layout", {}, {}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->GetResource("bad key", "layout").status().code(), StatusCode::kInvalidArgument);
  // Names: 1 to 200 of [0-9A-Za-z._:/-].
  const StreamRef one[] = {StreamOf("r", StreamKind::kResource, "x")};
  for (const std::string& bad :
       {std::string(), std::string(201, 'a'), std::string("calc/a b"), std::string("calc\\a"),
        std::string("caf\xc3\xa9"), std::string("a\0b", 3), std::string("x'y")}) {
    EXPECT_EQ(store->PutResource("k", bad, {}, one).code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_EQ(store->GetResource("k", bad).status().code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_EQ(store->DropResource("k", bad, DataLossError("x")).code(),
              StatusCode::kInvalidArgument)
        << bad;
    EXPECT_EQ(store->DeleteResource("k", bad).code(), StatusCode::kInvalidArgument) << bad;
  }
  const std::string longest = "calc/" + std::string(195, 'z');
  for (const std::string& good : {longest, std::string("Az09._:/-")}) {
    ASSERT_TRUE(store->PutResource("k", good, {}, one).ok()) << good;
    EXPECT_TRUE(store->GetResource("k", good).ok()) << good;
  }
  // Resource streams belong to no other half.
  const StreamRef resource_stream[] = {StreamOf("x", StreamKind::kResource, "x")};
  EXPECT_EQ(store->PutScene("k2", "", resource_stream).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->PutFactor("k", {}, resource_stream).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->Stat("k")->resources.size(), 2u);
  EXPECT_EQ(store->QuarantineLog()->size(), 1u);  // the DropResource above
}

// A record with all three kinds of halves (two resources), for the tests
// below.
struct Lit {
  RadiositySystem sys = FabricatedSystem<float>(400, 10, 1, 63);
  std::vector<EmitterResponse> resp = Responses(400, 1);
  SceneRecord scene = MakeRecord("lit", 3000, 3000, 63);
  Resource layout = MakeResource("layout", 5, 2, 150'000, 63);
  Resource desk = MakeResource("calc/desk", 1, 1, 100'000, 64);  // the same roles as layout's
  void Put(SceneStore& store) const {
    ASSERT_TRUE(PutRecord(store, scene).ok());
    ASSERT_TRUE(PutFactor(store, "lit", sys, resp).ok());
    ASSERT_TRUE(layout.Put(store, "lit").ok());
    ASSERT_TRUE(desk.Put(store, "lit").ok());
  }
  const Resource& Other(const std::string& name) const {
    return name == layout.name ? desk : layout;
  }
  // The scene and factor halves read back intact.
  void ExpectSceneAndFactor(SceneStore& store) const {
    auto s = GetRecord(store, "lit");
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    EXPECT_EQ(s->scene_blob, scene.scene_blob);
    auto f = GetFactor(store, "lit");
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    ExpectSame(sys, f->system);
    ASSERT_EQ(f->responses.size(), 1u);
    EXPECT_EQ(f->responses[0].radiosity, resp[0].radiosity);
  }
};

// Expects the resource `dropped` of "lit" dropped by a read that found
// damage, and only it.
void ExpectOnlyResourceDropped(SqliteSceneStore& store, const Lit& lit, const Resource& dropped,
                               const std::string& why) {
  auto got = store.GetResource("lit", dropped.name);
  EXPECT_EQ(got.status().code(), StatusCode::kDataLoss) << got.status().ToString();
  EXPECT_EQ(store.GetResource("lit", dropped.name).status().code(), StatusCode::kNotFound);
  const Resource& other = lit.Other(dropped.name);
  auto info = store.Stat("lit");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(FindResource(*info, dropped.name), nullptr);
  EXPECT_EQ(info->resource_bytes, other.bytes());
  EXPECT_TRUE(info->has_factor);
  EXPECT_EQ(*store.TotalBytes(), info->total_bytes());
  lit.ExpectSceneAndFactor(store);
  ExpectResource(store, "lit", other);
  auto log = store.QuarantineLog();
  ASSERT_TRUE(log.ok());
  ASSERT_EQ(log->size(), 1u);
  EXPECT_EQ((*log)[0].key, "lit");
  EXPECT_EQ((*log)[0].reason.rfind("resource " + dropped.name + " dropped: ", 0), 0u)
      << (*log)[0].reason;
  EXPECT_NE((*log)[0].reason.find(why), std::string::npos) << (*log)[0].reason;
  // It can be stored again.
  ASSERT_TRUE(dropped.Put(store, "lit").ok());
  ExpectResource(store, "lit", dropped);
}

TEST(SqliteSceneStore, DamagedResourceChunkIsDataLossAndDropsOnlyThatResource) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const Lit lit;
  auto store = OpenOrDie(db, Opt(0, 64 << 10));
  lit.Put(*store);
  {
    RawDb raw(db);  // one byte of chunk 1 of desk's stream, its checksums left as they were
    raw.Exec(
        "UPDATE chunks SET data = substr(data, 1, 99) || x'00' || substr(data, 101) "
        "WHERE seq = 1 AND stream_id = (SELECT id FROM streams WHERE resource = 'calc/desk' AND "
        "role = 'response/0')");
  }
  ExpectOnlyResourceDropped(*store, lit, lit.desk, "checksum");
}

TEST(SqliteSceneStore, DroppedResourceStreamIsDataLossAndDropsOnlyThatResource) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const Lit lit;
  auto store = OpenOrDie(db, Opt(0, 64 << 10));
  lit.Put(*store);
  {
    RawDb raw(db);  // a whole stream gone, consistently: only the manifest notices
    raw.Exec(
        "DELETE FROM chunks WHERE stream_id = (SELECT id FROM streams WHERE resource = 'layout' "
        "AND role = 'response/0'); "
        "DELETE FROM streams WHERE resource = 'layout' AND role = 'response/0';");
  }
  ExpectOnlyResourceDropped(*store, lit, lit.layout, "manifest");
}

TEST(SqliteSceneStore, StreamMovedBetweenResourcesIsDataLossForBoth) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const Lit lit;
  auto store = OpenOrDie(db, Opt(0, 64 << 10));
  lit.Put(*store);
  // desk's response/0 relabelled as layout's response/2 (intact chunks and
  // checksums): both manifests notice.
  RawDb(db).Exec(
      "UPDATE streams SET resource = 'layout', role = 'response/2' WHERE resource = 'calc/desk' "
      "AND role = 'response/0'");
  EXPECT_EQ(store->GetResource("lit", "layout").status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(store->GetResource("lit", "calc/desk").status().code(), StatusCode::kDataLoss);
  EXPECT_TRUE(store->Stat("lit")->resources.empty());
  lit.ExpectSceneAndFactor(*store);
  EXPECT_EQ(RawDb(db).Int("SELECT count(*) FROM streams WHERE kind = 4"), 0);
}

TEST(SqliteSceneStore, ResourceManifestMismatchIsDataLossAndDropsOnlyThatResource) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const Lit lit;
  auto store = OpenOrDie(db, Opt(0, 64 << 10));
  lit.Put(*store);
  RawDb(db).Exec(  // its lowest bit flipped
      "UPDATE resources SET manifest = CASE WHEN manifest & 1 THEN manifest - 1 "
      "ELSE manifest + 1 END WHERE name = 'layout'");
  ExpectOnlyResourceDropped(*store, lit, lit.layout, "manifest");
}

TEST(SqliteSceneStore, ResourceRowBytesMismatchIsDataLoss) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const Lit lit;
  auto store = OpenOrDie(db, Opt(0, 64 << 10));
  lit.Put(*store);
  RawDb(db).Exec("UPDATE resources SET bytes = bytes - 1 WHERE name = 'calc/desk'");
  ExpectOnlyResourceDropped(*store, lit, lit.desk, "sizes");
}

TEST(SqliteSceneStore, FactorChangesKeepTheResourcesAndDeleteRemovesThem) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  const Lit lit;
  auto store = OpenOrDie(db, Opt(0, 64 << 10));
  lit.Put(*store);
  const int64_t resources = lit.layout.bytes() + lit.desk.bytes();
  // Replacing the factor keeps the resources.
  ASSERT_TRUE(PutFactor(*store, "lit", lit.sys, {}).ok());
  ExpectResource(*store, "lit", lit.layout);
  ExpectResource(*store, "lit", lit.desk);
  // Dropping the factor keeps them.
  ASSERT_TRUE(store->DropFactor("lit", DataLossError("inconsistent")).ok());
  EXPECT_FALSE(store->Stat("lit")->has_factor);
  ExpectResource(*store, "lit", lit.layout);
  ExpectResource(*store, "lit", lit.desk);
  EXPECT_EQ(*store->TotalBytes(), 6000 + resources);
  // Dropping a resource keeps the factor and the other resource.
  ASSERT_TRUE(PutFactor(*store, "lit", lit.sys, lit.resp).ok());
  ASSERT_TRUE(
      store->DropResource("lit", "layout", FailedPreconditionError("format 3 is not read")).ok());
  EXPECT_EQ(store->GetResource("lit", "layout").status().code(), StatusCode::kNotFound);
  lit.ExpectSceneAndFactor(*store);
  ExpectResource(*store, "lit", lit.desk);
  auto log = store->QuarantineLog();
  ASSERT_TRUE(log.ok());
  ASSERT_EQ(log->size(), 2u);
  EXPECT_NE((*log)[1].reason.find("resource layout dropped: "), std::string::npos)
      << (*log)[1].reason;
  // Delete and DropRecord remove every half, every resource included.
  ASSERT_TRUE(lit.layout.Put(*store, "lit").ok());
  ASSERT_TRUE(store->Delete("lit").ok());
  EXPECT_EQ(store->GetResource("lit", "layout").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(RawDb(db).Int("SELECT count(*) FROM resources"), 0);
  lit.Put(*store);
  ASSERT_TRUE(store->DropRecord("lit", DataLossError("unparsable")).ok());
  EXPECT_EQ(store->Stat("lit").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(*store->TotalBytes(), 0);
  RawDb raw(db);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM streams"), 0);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM chunks"), 0);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM resources"), 0);
}

TEST(SqliteSceneStore, ResourceBytesCountAgainstTheBudget) {
  TempDir dir;
  auto store = OpenOrDie(dir.File("cache.db"), Opt(300'000, 64 << 10));
  for (const char* k : {"a", "b"}) {
    ASSERT_TRUE(PutRecord(*store, MakeRecord(k, 25'000, 25'000, 64)).ok());
  }
  const Resource big = MakeResource("layout", 1, 1, 80'000, 64);  // 160 KB
  ASSERT_TRUE(big.Put(*store, "a").ok());                         // 210 + 50 KB
  EXPECT_EQ(*store->TotalBytes(), 260'000);
  // b's layout pushes past the budget: a, least recently used, is evicted
  // with its resources; never b itself.
  ASSERT_TRUE(big.Put(*store, "b").ok());
  EXPECT_EQ(store->Stat("a").status().code(), StatusCode::kNotFound);
  ExpectResource(*store, "b", big);
  EXPECT_EQ(*store->TotalBytes(), 210'000);
  // Other halves' writes count the resources too: a factor that does not fit
  // beside them, and a record that alone exceeds the budget, are refused.
  ASSERT_TRUE(PutRecord(*store, MakeRecord("c", 25'000, 25'000, 65)).ok());
  ASSERT_TRUE(GetRecord(*store, "b").ok());  // c is now the least recently used
  ASSERT_TRUE(PutFactor(*store, "b", FabricatedSystem<float>(200, 0, 1, 64), {}).ok());  // ~80 KB
  EXPECT_EQ(store->Stat("c").status().code(), StatusCode::kNotFound);
  EXPECT_LE(*store->TotalBytes(), 300'000);
  const Resource huge = MakeResource("layout", 2, 0, 260'000, 66);
  EXPECT_EQ(huge.Put(*store, "b").code(), StatusCode::kResourceExhausted);
  ExpectResource(*store, "b", big);  // the previous layout stays
  EXPECT_TRUE(store->Stat("b")->has_factor);
  // A second resource counts with the first: replacing one frees its old
  // bytes only.
  const int64_t before = *store->TotalBytes();
  const auto room = static_cast<std::size_t>(300'000 - before);
  const Resource desk = MakeResource("calc/desk", 1, 0, room, 67);  // exactly fits
  ASSERT_TRUE(desk.Put(*store, "b").ok());
  EXPECT_EQ(*store->TotalBytes(), 300'000);
  const Resource desk_more = MakeResource("calc/desk", 2, 0, room + 1, 67);
  EXPECT_EQ(desk_more.Put(*store, "b").code(), StatusCode::kResourceExhausted);
  ExpectResource(*store, "b", desk);
  const Resource small = MakeResource("layout", 3, 0, 1000, 68);
  ASSERT_TRUE(small.Put(*store, "b").ok());
  ASSERT_TRUE(desk_more.Put(*store, "b").ok());  // fits beside the smaller layout
  ExpectResource(*store, "b", small);
  ExpectResource(*store, "b", desk_more);
  EXPECT_EQ(*store->TotalBytes(), store->Stat("b")->total_bytes());
}

TEST(SqliteSceneStore, FailedResourceWriteKeepsThePreviousResource) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  auto store = OpenOrDie(db, Opt(0, 1 << 20, 12 << 20));
  ASSERT_TRUE(PutRecord(*store, MakeRecord("k", 1000, 1000, 67)).ok());
  const Resource v1 = MakeResource("layout", 1, 1, 1 << 20, 67);
  ASSERT_TRUE(v1.Put(*store, "k").ok());
  // Disk full half way through v2 (16 MB against a 12 MB file cap).
  const Resource v2 = MakeResource("layout", 2, 3, 4 << 20, 68);
  const Status full = v2.Put(*store, "k");
  EXPECT_EQ(full.code(), StatusCode::kResourceExhausted) << full.ToString();
  ExpectResource(*store, "k", v1);
  EXPECT_EQ(store->Stat("k")->resources.at(0).summary.version, 1u);
  EXPECT_EQ(RawDb(db).Text("PRAGMA integrity_check"), "ok");
  // A smaller v2 fits.
  const Resource small = MakeResource("layout", 2, 1, 2 << 20, 69);
  ASSERT_TRUE(small.Put(*store, "k").ok());
  ExpectResource(*store, "k", small);
}

// Readers of a resource during its PutResource see the old or the new one,
// never a mix.
TEST(SqliteSceneStore, ReaderDuringAResourceWriteSeesTheOldResource) {
  TempDir dir;
  OnceHooks hooks;
  hooks.role = "response/0";
  auto store = OpenOrDie(dir.File("cache.db"), Opt(0, 16 << 10, 0, &hooks));
  ASSERT_TRUE(PutRecord(*store, MakeRecord("k", 10, 10, 70)).ok());
  const Resource v1 = MakeResource("layout", 1, 2, 100'000, 70);
  const Resource v2 = MakeResource("layout", 2, 2, 100'000, 71);
  ASSERT_TRUE(v1.Put(*store, "k").ok());
  bool checked = false;
  hooks.on_write = [&] {  // inside the write transaction of v2
    ExpectResource(*store, "k", v1);
    checked = true;
  };
  ASSERT_TRUE(v2.Put(*store, "k").ok());
  EXPECT_TRUE(checked);
  ExpectResource(*store, "k", v2);
}

// A ResourceSink that reads into one buffer per role, or fails with `fail`.
class BufferSink : public ResourceSink {
 public:
  Status fail;
  ResourceSummary summary;
  std::map<std::string, std::vector<char>, std::less<>> streams;
  Status Begin(const SceneInfo&, const ResourceSummary& s) override {
    summary = s;
    return fail;
  }
  StatusOr<void*> Allocate(std::string_view role, uint64_t size) override {
    std::vector<char>& b = streams[std::string(role)];
    b.resize(size + 1);  // never empty: a valid address
    return static_cast<void*>(b.data());
  }
};

// The sink form reads a large stream straight into the caller's memory, on
// several threads; a sink's error other than DATA_LOSS drops nothing, its
// DATA_LOSS drops the resource.
TEST(SqliteSceneStore, ResourceSinkReadsLargeStreamsInParallelAndItsErrorsAreReturned) {
  TempDir dir;
  Options o = Opt(0, 16 << 10);
  o.read_threads = 3;
  auto store = OpenOrDie(dir.File("cache.db"), o);
  ASSERT_TRUE(PutRecord(*store, MakeRecord("k", 10, 10, 75)).ok());
  const Resource r = MakeResource("calc/big", 7, 1, 1 << 20, 75);  // 64 chunks per stream
  ASSERT_TRUE(r.Put(*store, "k").ok());
  BufferSink sink;
  ASSERT_TRUE(store->GetResource("k", "calc/big", sink).ok());
  EXPECT_EQ(sink.summary.version, 7u);
  ASSERT_EQ(sink.streams.size(), 2u);
  for (const auto& [role, bytes] : r.streams) {
    const std::vector<char>& got = sink.streams.at(role);
    ASSERT_EQ(got.size(), bytes.size() + 1);
    EXPECT_EQ(std::memcmp(got.data(), bytes.data(), bytes.size()), 0) << role;
  }
  BufferSink unimplemented;
  unimplemented.fail = Status(StatusCode::kUnimplemented, "format 7");
  EXPECT_EQ(store->GetResource("k", "calc/big", unimplemented).code(), StatusCode::kUnimplemented);
  ExpectResource(*store, "k", r);
  BufferSink damaged;
  damaged.fail = DataLossError("inconsistent");
  EXPECT_EQ(store->GetResource("k", "calc/big", damaged).code(), StatusCode::kDataLoss);
  EXPECT_EQ(store->GetResource("k", "calc/big").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store->QuarantineLog()->size(), 1u);
}

}  // namespace
}  // namespace relight::storage
