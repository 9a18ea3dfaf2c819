// kill -9 of a real relightd during factorization and during the factor
// write, and a stored chunk corrupted between two runs. After each fault the
// server is restarted on the same database and must: serve every scene whose
// factor was acknowledged bit-identically without a new upload, recompute an
// interrupted or damaged one automatically from its stored source, and never
// answer from a partial or corrupt factor.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cstdio>
#include <fstream>
#include <iterator>
#include <memory>
#include <optional>
#include <thread>
#include <vector>

#include "tests/faults/fault_test_util.h"
#include "tests/faults/relightd_process.h"
#include "tests/service/service_fixture.h"

namespace relight::faults {
namespace {

using relight::testing::DirectSolver;
using relight::testing::RelativeError;
using relight::testing::TempDir;
using Clock = std::chrono::steady_clock;

// The scene the kills interrupt: 3456 patches, three channel factors of
// 24 MB each (72 MB written in one transaction: past SQLite's 1000-page
// automatic checkpoint, so COMMIT also checkpoints); form factors ~0.3 s,
// factoring ~0.5 s, factor write ~0.2 s on an idle 2-core machine.
constexpr double kBigEdge = 1.0 / 24;
constexpr double kSmallEdge = 0.25;  // 96 patches: the scene that must survive

std::string SqlText(const std::string& db, const std::string& sql) {
  sqlite3* raw = nullptr;
  if (sqlite3_open_v2(db.c_str(), &raw, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    sqlite3_close(raw);
    return "cannot open " + db;
  }
  sqlite3_busy_timeout(raw, 10000);
  sqlite3_stmt* s = nullptr;
  std::string out;
  if (sqlite3_prepare_v2(raw, sql.c_str(), -1, &s, nullptr) != SQLITE_OK) {
    out = std::string("prepare: ") + sqlite3_errmsg(raw);
  } else {
    while (sqlite3_step(s) == SQLITE_ROW) {
      if (!out.empty()) out += "\n";
      const unsigned char* t = sqlite3_column_text(s, 0);
      out += t != nullptr ? reinterpret_cast<const char*>(t) : "NULL";
    }
  }
  sqlite3_finalize(s);
  sqlite3_close(raw);
  return out;
}

std::string IntegrityCheck(const std::string& db) { return SqlText(db, "PRAGMA integrity_check"); }
int QuarantineRows(const std::string& db) {
  return std::atoi(SqlText(db, "SELECT count(*) FROM quarantine").c_str());
}

// Bytes the process has written with write()-family calls (/proc/PID/io
// wchar; the server writes little else than the database while factoring).
int64_t WrittenBytes(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/io");
  std::string key;
  int64_t value = 0;
  while (in >> key >> value) {
    if (key == "wchar:") return value;
  }
  return -1;
}

class CrashRestartTest : public ::testing::Test {
 protected:
  CrashRestartTest()
      : server_({dir_.File("relight.db"), dir_.File("relightd.log"), {"--threads=2"}, 0}) {}

  void SetUp() override {
    ASSERT_TRUE(server_.Start().ok());
    auto small = UploadReady(server_.client(), Box(), BoxOptions(kSmallEdge, "survivor"));
    ASSERT_TRUE(small.ok()) << small.status().ToString();
    small_id_ = *small;
    small_requests_ = ProbeRequests(small_id_, 6 * 4 * 4);
    auto answers = Answers(server_.client(), small_requests_);
    ASSERT_TRUE(answers.ok()) << answers.status().ToString();
    small_answers_ = *answers;
  }

  void TearDown() override {
    if (HasFailure()) std::fprintf(stderr, "relightd log:\n%s\n", server_.Log().c_str());
  }

  std::string db() const { return dir_.File("relight.db"); }

  // After a restart: the acknowledged scene is READY without an upload and
  // answers bit-identically (loaded from the store).
  void ExpectSurvivorIntact() {
    auto st = server_.client().GetScene(small_id_);
    ASSERT_TRUE(st.ok()) << st.status().ToString();
    EXPECT_EQ(st->state(), v1::READY);
    auto answers = Answers(server_.client(), small_requests_);
    ASSERT_TRUE(answers.ok()) << answers.status().ToString();
    EXPECT_EQ(*answers, small_answers_);
  }

  // The big scene's answers against the engine's direct solve of the same
  // upload (computed once, in this process).
  void ExpectBigMatchesEngine(const std::string& id) {
    if (!direct_) direct_.emplace(Box(), BoxOptions(kBigEdge, "big"));
    const std::vector<v1::RelightRequest> requests = ProbeRequests(id, direct_->num_patches());
    auto answers = Answers(server_.client(), requests);
    ASSERT_TRUE(answers.ok()) << answers.status().ToString();
    for (std::size_t i = 0; i < requests.size(); ++i) {
      EXPECT_LT(RelativeError((*answers)[i], direct_->Solve(direct_->EmissionOf(requests[i]))),
                1e-5)
          << "request " << i;
    }
  }

  // The number of "<id>: READY" lines in the log.
  int ReadyLines(const std::string& id) const {
    const std::string log = server_.Log();
    const std::string needle = "scene " + id + ": READY";
    int n = 0;
    for (std::size_t at = log.find(needle); at != std::string::npos; at = log.find(needle, at + 1))
      ++n;
    return n;
  }

  TempDir dir_;
  RelightdProcess server_;
  std::string small_id_;
  std::vector<v1::RelightRequest> small_requests_;
  std::vector<std::vector<float>> small_answers_;
  std::optional<DirectSolver> direct_;
};

TEST_F(CrashRestartTest, KillDuringFactorizationRecomputesOnRestartWithoutUpload) {
  auto up = server_.client().Upload(Box(), BoxOptions(kBigEdge, "big"));
  ASSERT_TRUE(up.ok()) << up.status().ToString();
  const std::string id = up->scene_id();
  // Kill points: inside the form factors, and inside the Cholesky
  // factorizations. The progress bar is time-based (elapsed / (elapsed +
  // ETA)), so no fixed value marks a point inside a stage; the engine's own
  // progress reports do, and a stage's first one is sent at once: in
  // FACTORING it comes from the first Cholesky factorization. So each kill
  // comes at the first status of its stage whose progress moved past the
  // stage's entry. The restart re-queues the scene from its stored source,
  // so each run's recomputation is the next kill's victim.
  for (const v1::SceneState state : {v1::FORM_FACTORS, v1::FACTORING}) {
    SCOPED_TRACE(v1::SceneState_Name(state));
    std::optional<double> first;
    int moved = 0;
    auto seen = WatchUntil(server_.client(), id, [&](const v1::SceneStatus& s) {
      if (s.state() == v1::READY || s.state() == v1::FAILED) return true;
      if (s.state() != state) return false;
      if (!first) {
        first = s.progress();
        return false;
      }
      if (s.progress() > *first) ++moved;
      return moved >= 1;
    });
    ASSERT_TRUE(seen.ok()) << seen.status().ToString();
    ASSERT_EQ(seen->state(), state) << "the kill point was passed: " << seen->DebugString();
    server_.Kill();
    EXPECT_EQ(ReadyLines(id), 0);
    std::printf("killed in %s at progress %.2f\n", v1::SceneState_Name(state).c_str(),
                seen->progress());

    ASSERT_TRUE(server_.Start().ok());
    ExpectSurvivorIntact();
    auto st = server_.client().GetScene(id);
    ASSERT_TRUE(st.ok()) << st.status().ToString();  // registered from the store, no upload
    EXPECT_NE(st->state(), v1::READY);
    EXPECT_NE(st->state(), v1::FAILED) << st->failure();
    EXPECT_EQ(IntegrityCheck(db()), "ok");
  }
  auto ready = server_.client().WaitReady(id, {}, std::chrono::seconds(300));
  ASSERT_TRUE(ready.ok()) << ready.status().ToString();
  ExpectBigMatchesEngine(id);
  auto stats = server_.client().GetServerStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->uploads(), 0u);  // nothing was uploaded again
  EXPECT_EQ(stats->factorizations(), 1u);
  EXPECT_EQ(QuarantineRows(db()), 0);
  EXPECT_NE(server_.Log().find("re-queued 1 unfinished"), std::string::npos);
  EXPECT_EQ(server_.Stop(), 0);
}

TEST_F(CrashRestartTest, KillDuringFactorWriteNeverServesAPartialFactor) {
  if (WrittenBytes(server_.pid()) < 0) GTEST_SKIP() << "/proc/PID/io is not readable here";
  auto up = server_.client().Upload(Box(), BoxOptions(kBigEdge, "big"));
  ASSERT_TRUE(up.ok()) << up.status().ToString();
  const std::string id = up->scene_id();
  auto first = server_.client().GetScene(id);
  ASSERT_TRUE(first.ok());
  // The factor's stored size: three RFP arrays of n(n+1)/2 floats.
  const int64_t n = first->num_patches();
  const int64_t factor_bytes = 3 * n * (n + 1) / 2 * 4;
  // Kill points, as bytes written since FACTORING began: the transaction
  // writes about factor_bytes into the WAL (pages spill from SQLite's 16 MiB
  // cache while the chunk rows are inserted, the rest at COMMIT, then the
  // WAL fsync), and the automatic checkpoint inside the same COMMIT copies
  // them again into the main file. Before the fsync the factor must be
  // absent after a restart; around it, absent or whole; in the checkpoint,
  // whole (it was durable) -- never partial or corrupt.
  struct Point {
    const char* what;
    double of_factor;
    bool must_be_whole;
  };
  const Point points[] = {{"chunk rows, early", 0.03, false},
                          {"chunk rows, middle", 0.5, false},
                          {"COMMIT (last WAL frames, fsync)", 0.98, false},
                          {"checkpoint into the main file", 1.5, true}};
  // Under the sanitizers (CI's second build) each point costs a factorization
  // of the big scene at a tenth of the speed: two points there (one before
  // the fsync, one after), all four in the optimized build.
  const std::vector<Point> run = kUnderSanitizer
                                     ? std::vector<Point>{points[1], points[3]}
                                     : std::vector<Point>(std::begin(points), std::end(points));
  for (const Point& point : run) {
    SCOPED_TRACE(point.what);
    auto factoring = WatchUntil(server_.client(), id, [](const v1::SceneStatus& s) {
      return s.state() == v1::FACTORING || s.state() == v1::READY || s.state() == v1::FAILED;
    });
    ASSERT_TRUE(factoring.ok()) << factoring.status().ToString();
    ASSERT_EQ(factoring->state(), v1::FACTORING) << factoring->DebugString();
    const int readies_before = ReadyLines(id);
    const int64_t base = WrittenBytes(server_.pid());
    const int64_t target = base + static_cast<int64_t>(point.of_factor * double(factor_bytes));
    const Clock::time_point give_up =
        Clock::now() + std::chrono::seconds(kUnderSanitizer ? 600 : 120);
    int64_t written = base;
    for (int spins = 1; (written = WrittenBytes(server_.pid())) < target && Clock::now() < give_up;
         ++spins) {
      // Now and then: stop waiting if the write finished short of the point.
      if (spins % 200 == 0 && ReadyLines(id) > readies_before) break;
      std::this_thread::sleep_for(std::chrono::microseconds(500));
    }
    server_.Kill();
    ASSERT_GE(written, target) << "the write never got that far";
    const bool acknowledged = ReadyLines(id) > readies_before;
    std::printf("killed in %s: %.1f MB written of a %.1f MB factor%s\n", point.what,
                double(written - base) / 1e6, double(factor_bytes) / 1e6,
                acknowledged ? " (after READY: too late for this point)" : "");

    ASSERT_TRUE(server_.Start().ok());
    EXPECT_EQ(IntegrityCheck(db()), "ok");
    ExpectSurvivorIntact();
    auto st = server_.client().GetScene(id);
    ASSERT_TRUE(st.ok()) << st.status().ToString();
    const bool whole = st->state() == v1::READY;
    std::printf("  after restart: the interrupted factor is %s\n",
                whole ? "whole (READY)" : "absent (re-queued)");
    if (point.must_be_whole) {
      EXPECT_TRUE(whole) << "a factor past its WAL fsync was lost";
    }
    if (whole) {
      ExpectBigMatchesEngine(id);  // whole means whole: read back, verified, right
      // Start the next point's write from scratch.
      ASSERT_TRUE(server_.client().DeleteScene(id).ok());
      auto again = server_.client().Upload(Box(), BoxOptions(kBigEdge, "big"));
      ASSERT_TRUE(again.ok()) << again.status().ToString();
      ASSERT_EQ(again->scene_id(), id);
    } else {
      EXPECT_NE(st->state(), v1::FAILED) << st->failure();
    }
  }
  auto ready = server_.client().WaitReady(id, {}, std::chrono::seconds(300));
  ASSERT_TRUE(ready.ok()) << ready.status().ToString();
  ExpectBigMatchesEngine(id);
  EXPECT_EQ(QuarantineRows(db()), 0);  // nothing damaged was ever read
  EXPECT_EQ(server_.Stop(), 0);
  // Acknowledged: a graceful restart serves it from the store.
  ASSERT_TRUE(server_.Start().ok());
  ExpectSurvivorIntact();
  ExpectBigMatchesEngine(id);
  EXPECT_EQ(server_.client().GetServerStats()->factorizations(), 0u);
}

// Flips one bit of the `seq`-th chunk row (-1: the last) of stream `role` of
// `key`, in the file, as a bad sector would. The server must be stopped.
void FlipStoredBit(const std::string& db, const std::string& key, const std::string& role,
                   int seq) {
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(db.c_str(), &raw), SQLITE_OK);
  std::unique_ptr<sqlite3, int (*)(sqlite3*)> hold(raw, sqlite3_close);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(raw,
                               "SELECT chunks.rowid, length(chunks.data) FROM chunks JOIN streams "
                               "ON streams.id = chunks.stream_id WHERE streams.scene_key = ?1 AND "
                               "streams.role = ?2 ORDER BY chunks.seq",
                               -1, &st, nullptr),
            SQLITE_OK)
      << sqlite3_errmsg(raw);
  sqlite3_bind_text(st, 1, key.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(st, 2, role.c_str(), -1, SQLITE_TRANSIENT);
  std::vector<std::pair<sqlite3_int64, int>> rows;
  while (sqlite3_step(st) == SQLITE_ROW)
    rows.emplace_back(sqlite3_column_int64(st, 0), sqlite3_column_int(st, 1));
  sqlite3_finalize(st);
  ASSERT_FALSE(rows.empty()) << "no stream " << role << " of " << key;
  const auto [rowid, length] = seq < 0 ? rows.back() : rows.at(static_cast<std::size_t>(seq));
  sqlite3_blob* blob = nullptr;
  ASSERT_EQ(sqlite3_blob_open(raw, "main", "chunks", "data", rowid, 1, &blob), SQLITE_OK);
  const int offset = length / 2;
  unsigned char byte = 0;
  ASSERT_EQ(sqlite3_blob_read(blob, &byte, 1, offset), SQLITE_OK);
  byte ^= 0x04;
  ASSERT_EQ(sqlite3_blob_write(blob, &byte, 1, offset), SQLITE_OK);
  sqlite3_blob_close(blob);
}

TEST(CorruptChunkTest, FlippedBitIsRecomputedOrReuploadedNeverServed) {
  TempDir dir;
  const std::string db = dir.File("relight.db");
  RelightdProcess server({db, dir.File("relightd.log"), {"--threads=2"}, 0});
  ASSERT_TRUE(server.Start().ok());
  // 1176 patches: every RFP array spans 3 chunk rows.
  const client::UploadOptions options = BoxOptions(1.0 / 14, "corruptible");
  auto id = UploadReady(server.client(), Box(), options);
  ASSERT_TRUE(id.ok()) << id.status().ToString();
  const std::vector<v1::RelightRequest> requests = ProbeRequests(*id, 1176);
  auto reference = Answers(server.client(), requests);
  ASSERT_TRUE(reference.ok()) << reference.status().ToString();

  struct Damage {
    const char* role;
    int seq;
    bool whole_record;  // the scene's own source is damaged: a new upload is needed
  };
  const Damage damages[] = {{"factor/0/rfp", 0, false}, {"factor/2/rfp", -1, false},
                            {"factor/1/rfp", 1, false}, {"factor/meta", 0, false},
                            {"responses", 0, false},    {"patches", 0, true},
                            {"scene", 0, true}};
  int quarantined = 0;
  for (const Damage& d : damages) {
    SCOPED_TRACE(std::string(d.role) + " chunk " + std::to_string(d.seq));
    ASSERT_EQ(server.Stop(), 0);
    FlipStoredBit(db, *id, d.role, d.seq);
    ASSERT_TRUE(server.Start().ok());
    // The first use reads the factor and finds the damage: never an answer
    // from it. Any answer that does come back is the reference, bit for bit.
    auto during = server.client().Solve(requests[0]);
    if (during.ok()) {
      ADD_FAILURE() << "answered from a damaged record";
      EXPECT_EQ(client::Radiosity(*during), (*reference)[0]);
    } else if (d.whole_record) {
      EXPECT_EQ(during.status().code(), StatusCode::kNotFound) << during.status().ToString();
      EXPECT_NE(during.status().message().find("upload it again"), std::string::npos);
      auto again = server.client().Upload(Box(), options);
      ASSERT_TRUE(again.ok()) << again.status().ToString();
      EXPECT_EQ(again->scene_id(), *id);
      EXPECT_FALSE(again->cache_hit());
    } else {
      EXPECT_EQ(during.status().code(), StatusCode::kFailedPrecondition)
          << during.status().ToString();
    }
    EXPECT_EQ(QuarantineRows(db), ++quarantined);
    auto ready = server.client().WaitReady(*id, {}, std::chrono::seconds(300));
    ASSERT_TRUE(ready.ok()) << ready.status().ToString();
    auto after = Answers(server.client(), requests);
    ASSERT_TRUE(after.ok()) << after.status().ToString();
    for (std::size_t i = 0; i < requests.size(); ++i) {
      // Recomputed from the same scene on the same machine and thread count:
      // the pipeline is deterministic.
      EXPECT_EQ((*after)[i], (*reference)[i]) << "request " << i;
    }
    EXPECT_EQ(server.client().GetServerStats()->factorizations(), 1u);
    EXPECT_EQ(IntegrityCheck(db), "ok");  // the damage was in the payload, not SQLite's structure
  }
  EXPECT_EQ(server.Stop(), 0);
  if (::testing::Test::HasFailure())
    std::fprintf(stderr, "relightd log:\n%s\n", server.Log().c_str());
}

}  // namespace
}  // namespace relight::faults
