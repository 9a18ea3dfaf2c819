// kill -9 during a factor write, and a second process on the same file. The
// writes happen in a helper process (storage_crash_writer, spawned with
// posix_spawn: no fork() inside this multithreaded process) that SIGKILLs
// itself at an injection point.
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sqlite3.h>
#include <sys/wait.h>

#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "storage/sqlite_scene_store.h"
#include "tests/storage/storage_test_util.h"

extern char** environ;

namespace relight::storage {
namespace {

using record::GetFactor;
using record::PutFactor;
using testing::FabricatedSystem;
using testing::PutRecord;
using testing::SystemFingerprint;
using testing::TempDir;

constexpr int kPatches = 2500;  // 12.5 MB float factor: 12 chunk rows, spills the page cache

struct ChildResult {
  bool killed = false;  // by SIGKILL
  int exit_code = -1;
};

ChildResult RunWriter(const std::vector<std::string>& args) {
  std::vector<std::string> all = {RELIGHT_CRASH_WRITER};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  EXPECT_EQ(posix_spawn(&pid, argv[0], nullptr, nullptr, argv.data(), environ), 0);
  int status = 0;
  EXPECT_EQ(waitpid(pid, &status, 0), pid);
  ChildResult r;
  r.killed = WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL;
  if (WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
  return r;
}

std::string IntegrityCheck(const std::string& db) {
  sqlite3* raw = nullptr;
  EXPECT_EQ(sqlite3_open(db.c_str(), &raw), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(raw, "PRAGMA integrity_check", -1, &s, nullptr), SQLITE_OK);
  std::string out;
  while (sqlite3_step(s) == SQLITE_ROW)
    out += reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
  sqlite3_finalize(s);
  sqlite3_close(raw);
  return out;
}

uint64_t Expected(uint64_t seed) {
  static std::map<uint64_t, uint64_t> cache;
  auto it = cache.find(seed);
  if (it == cache.end()) {
    it =
        cache.emplace(seed, SystemFingerprint(FabricatedSystem<float>(kPatches, 8, 1, seed))).first;
  }
  return it->second;
}

struct KillPoint {
  std::string mode;
  long k;
};

TEST(StorageCrash, KillDuringFactorWriteLosesNothingAcknowledged) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  // Points (a 12.5 MB factor, 13 chunk rows; COMMIT writes ~400 WAL frame
  // pieces, then one fsync; the close after the acknowledgement checkpoints
  // with ~200 writes): between chunk inserts (first, middle, last), inside
  // COMMIT (first WAL write, a middle one, the last one, the fsync that makes
  // it durable), and during the checkpoint of an acknowledged factor.
  const std::vector<KillPoint> points = {
      {"chunk", 1},           {"chunk", 7},          {"chunk", 13},      {"commit-io", 1},
      {"commit-io", 200},     {"commit-io", 402},    {"commit-sync", 1}, {"checkpoint-io", 1},
      {"checkpoint-io", 100}, {"checkpoint-io", 190}};
  std::map<std::string, uint64_t> acked;  // key -> seed
  auto ack = [&](const std::string& key, uint64_t seed) {
    const ChildResult r =
        RunWriter({db, key, std::to_string(kPatches), std::to_string(seed), "none", "0"});
    ASSERT_FALSE(r.killed);
    ASSERT_EQ(r.exit_code, 0);
    acked[key] = seed;
  };
  ack("ack0", 100);
  for (std::size_t i = 0; i < points.size(); ++i) {
    SCOPED_TRACE(points[i].mode + " " + std::to_string(points[i].k));
    const std::string key = "crash" + std::to_string(i);
    const uint64_t seed = 200 + i;
    const ChildResult r = RunWriter({db, key, std::to_string(kPatches), std::to_string(seed),
                                     points[i].mode, std::to_string(points[i].k)});
    ASSERT_TRUE(r.killed) << "the kill point was never reached (exit " << r.exit_code << ")";
    EXPECT_EQ(IntegrityCheck(db), "ok");
    {
      auto store = SqliteSceneStore::Open(db, {});
      ASSERT_TRUE(store.ok()) << store.status().ToString();
      for (const auto& [k, s] : acked) {
        auto got = GetFactor(**store, k);
        ASSERT_TRUE(got.ok()) << k << ": " << got.status().ToString();
        EXPECT_EQ(SystemFingerprint(got->system), Expected(s)) << k;
      }
      auto got = GetFactor(**store, key);       // interrupted: absent or whole
      if (points[i].mode == "checkpoint-io") {  // it was acknowledged: present
        ASSERT_TRUE(got.ok()) << got.status().ToString();
        EXPECT_EQ(SystemFingerprint(got->system), Expected(seed));
      } else if (got.ok()) {
        EXPECT_EQ(SystemFingerprint(got->system), Expected(seed));
      } else {
        EXPECT_EQ(got.status().code(), StatusCode::kNotFound) << got.status().ToString();
      }
      std::printf("killed at %s %ld: interrupted factor %s\n", points[i].mode.c_str(), points[i].k,
                  got.ok() ? "whole" : "absent");
      auto log = (*store)->QuarantineLog();
      ASSERT_TRUE(log.ok());
      EXPECT_TRUE(log->empty()) << log->front().reason;
    }
    EXPECT_EQ(IntegrityCheck(db), "ok");
    ack("ack" + std::to_string(i + 1), 300 + i);  // writes after a crash work
  }
}

TEST(StorageCrash, SecondProcessIsRefusedWhileTheCacheIsOpen) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  auto store = SqliteSceneStore::Open(db, {});
  ASSERT_TRUE(store.ok());
  const ChildResult r = RunWriter({db, "x", "10", "1", "open", "0"});
  EXPECT_FALSE(r.killed);
  EXPECT_EQ(r.exit_code, 3);  // FAILED_PRECONDITION: in use by another process
  store->reset();
  EXPECT_EQ(RunWriter({db, "x", "10", "1", "open", "0"}).exit_code, 0);
}

TEST(StorageCrash, TwoProcessesSharingTheFileDoNotCorruptIt) {
  TempDir dir;
  const std::string db = dir.File("cache.db");
  SqliteSceneStore::Options o;
  o.exclusive_process = false;
  o.busy_timeout_ms = 20000;
  auto store = SqliteSceneStore::Open(db, o);
  ASSERT_TRUE(store.ok());
  // The child writes while this process writes: SQLite's locks serialize them.
  std::vector<std::string> args = {db,  "child", std::to_string(kPatches), "7", "none",
                                   "0", "shared"};
  std::vector<char*> argv;
  std::string exe = RELIGHT_CRASH_WRITER;
  argv.push_back(exe.data());
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  ASSERT_EQ(posix_spawn(&pid, argv[0], nullptr, nullptr, argv.data(), environ), 0);
  const engine::RadiositySystem mine = FabricatedSystem<float>(kPatches, 8, 1, 8);
  for (int i = 0; i < 3; ++i) {
    const std::string key = "parent" + std::to_string(i);
    ASSERT_TRUE(PutRecord(**store, testing::MakeRecord(key, 1000, 1000, 8)).ok());
    const Status st = PutFactor(**store, key, mine, {});
    ASSERT_TRUE(st.ok()) << st.ToString();
  }
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_EQ(IntegrityCheck(db), "ok");
  auto child = GetFactor(**store, "child");
  ASSERT_TRUE(child.ok()) << child.status().ToString();
  EXPECT_EQ(SystemFingerprint(child->system), Expected(7));
  for (int i = 0; i < 3; ++i) {
    auto got = GetFactor(**store, "parent" + std::to_string(i));
    ASSERT_TRUE(got.ok());
    EXPECT_EQ(SystemFingerprint(got->system), SystemFingerprint(mine));
  }
}

}  // namespace
}  // namespace relight::storage
