// A full disk under a real relightd: the server runs with RLIMIT_FSIZE (set
// by relight_fault_launcher, SIGXFSZ ignored), so a database or WAL write
// past the limit fails with EFBIG exactly where a full disk fails with
// ENOSPC. No root, no tmpfs. Expected (docs/robustness.md, "Faults"):
// - an upload whose scene cannot be stored durably is refused with
//   RESOURCE_EXHAUSTED naming the cause, and nothing is registered;
// - a factor that cannot be stored is still served from memory, and the
//   failure is logged; after a restart the scene is recomputed from its
//   stored source;
// - the server stays up, and data stored earlier stays intact and is served
//   bit-identically, also after restarts.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cstdio>

#include "tests/faults/fault_test_util.h"
#include "tests/faults/relightd_process.h"
#include "tests/service/service_fixture.h"

namespace relight::faults {
namespace {

using relight::testing::DirectSolver;
using relight::testing::RelativeError;
using relight::testing::TempDir;

std::string IntegrityCheck(const std::string& db) {
  sqlite3* raw = nullptr;
  std::string out;
  if (sqlite3_open(db.c_str(), &raw) == SQLITE_OK) {
    sqlite3_stmt* s = nullptr;
    if (sqlite3_prepare_v2(raw, "PRAGMA integrity_check", -1, &s, nullptr) == SQLITE_OK) {
      while (sqlite3_step(s) == SQLITE_ROW)
        out += reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
    }
    sqlite3_finalize(s);
  }
  sqlite3_close(raw);
  return out;
}

TEST(DiskFullTest, UploadsAreRefusedFactorsServedFromMemoryOlderDataIntact) {
  TempDir dir;
  const std::string db = dir.File("relight.db");
  auto server = [&](int64_t limit, const std::string& log) {
    return std::make_unique<RelightdProcess>(
        RelightdProcess::Options{db, dir.File(log), {"--threads=2"}, limit});
  };

  // 1. Room: a small scene is stored and its answers recorded.
  auto roomy = server(0, "1-roomy.log");
  ASSERT_TRUE(roomy->Start().ok());
  auto small = UploadReady(roomy->client(), Box(), BoxOptions(0.25, "older"));
  ASSERT_TRUE(small.ok()) << small.status().ToString();
  const std::vector<v1::RelightRequest> small_requests = ProbeRequests(*small, 96);
  auto small_answers = Answers(roomy->client(), small_requests);
  ASSERT_TRUE(small_answers.ok()) << small_answers.status().ToString();
  ASSERT_EQ(roomy->Stop(), 0);

  auto expect_older_intact = [&](RelightdProcess& p) {
    auto answers = Answers(p.client(), small_requests);
    ASSERT_TRUE(answers.ok()) << answers.status().ToString();
    EXPECT_EQ(*answers, *small_answers);
  };

  // 2. Full: no file may grow past 48 KiB (less than one 64 KiB page frame
  // of the WAL), so no write transaction can commit. Reads still work.
  {
    auto full = server(48 << 10, "2-full.log");
    ASSERT_TRUE(full->Start().ok());
    expect_older_intact(*full);
    auto refused = full->client().Upload(Box(), BoxOptions(0.5, "refused"));
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.status().code(), StatusCode::kResourceExhausted)
        << refused.status().ToString();
    EXPECT_NE(refused.status().message().find("cannot store the uploaded scene"),
              std::string::npos);
    EXPECT_NE(refused.status().message().find("disk is full"), std::string::npos);
    std::printf("upload on a full disk: %s\n", refused.status().ToString().c_str());
    auto listed = full->client().ListScenes();
    ASSERT_TRUE(listed.ok()) << listed.status().ToString();
    EXPECT_EQ(listed->size(), 1u);  // the refused scene was never registered
    expect_older_intact(*full);
    auto stats = full->client().GetServerStats();
    ASSERT_TRUE(stats.ok()) << stats.status().ToString();
    EXPECT_EQ(full->Stop(), 0);
    if (HasFailure()) std::fprintf(stderr, "relightd log:\n%s\n", full->Log().c_str());
  }

  // 3. Nearly full: 16 MiB per file holds a scene's source but not its
  // 72 MB factor (3456 patches, three channels).
  const client::UploadOptions big_options = BoxOptions(1.0 / 24, "too-big-to-store");
  std::string big_id;
  const DirectSolver direct(Box(), big_options);
  auto expect_big_right = [&](RelightdProcess& p) {
    const std::vector<v1::RelightRequest> requests = ProbeRequests(big_id, direct.num_patches());
    auto answers = Answers(p.client(), requests);
    ASSERT_TRUE(answers.ok()) << answers.status().ToString();
    for (std::size_t i = 0; i < requests.size(); ++i) {
      EXPECT_LT(RelativeError((*answers)[i], direct.Solve(direct.EmissionOf(requests[i]))), 1e-5)
          << i;
    }
  };
  {
    auto tight = server(16 << 20, "3-tight.log");
    ASSERT_TRUE(tight->Start().ok());
    auto big = UploadReady(tight->client(), Box(), big_options);
    ASSERT_TRUE(big.ok()) << big.status().ToString();
    big_id = *big;
    auto st = tight->client().GetScene(big_id);
    ASSERT_TRUE(st.ok());
    EXPECT_EQ(st->state(), v1::READY);
    EXPECT_TRUE(st->resident());
    expect_big_right(*tight);  // served from memory
    expect_older_intact(*tight);
    const std::string log = tight->Log();
    const std::size_t at = log.find("scene " + big_id + ": factor not cached: RESOURCE_EXHAUSTED");
    EXPECT_NE(at, std::string::npos) << log;
    if (at != std::string::npos)
      std::printf("logged: %s\n", log.substr(at, log.find('\n', at) - at).c_str());
    EXPECT_EQ(tight->Stop(), 0);
    if (HasFailure()) std::fprintf(stderr, "relightd log:\n%s\n", tight->Log().c_str());
  }
  EXPECT_EQ(IntegrityCheck(db), "ok");

  // 4. Space again: the older scene is intact; the unstored factor is
  // recomputed from the stored source without an upload, and now stored.
  auto freed = server(0, "4-freed.log");
  ASSERT_TRUE(freed->Start().ok());
  expect_older_intact(*freed);
  auto ready = freed->client().WaitReady(big_id, {}, std::chrono::seconds(300));
  ASSERT_TRUE(ready.ok()) << ready.status().ToString();
  expect_big_right(*freed);
  EXPECT_EQ(freed->client().GetServerStats()->uploads(), 0u);
  EXPECT_EQ(freed->Log().find("factor not cached"), std::string::npos);
  EXPECT_EQ(freed->Stop(), 0);
  EXPECT_EQ(IntegrityCheck(db), "ok");
}

}  // namespace
}  // namespace relight::faults
