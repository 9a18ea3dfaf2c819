// Chunked streams on raw connections: the parallel read's rule that the
// caller's connection decides, whatever snapshot a helper connection has.
#include "storage/chunked_stream.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "storage/schema.h"
#include "storage/sqlite_db.h"
#include "tests/support/temp_dir.h"

namespace relight::storage::internal {
namespace {

using relight::testing::TempDir;

constexpr int64_t kChunk = 64 << 10;
constexpr int64_t kChunks = 48;  // >= kParallelReadMinChunks: the helpers take part

static_assert(kChunks >= kParallelReadMinChunks);

class Db {
 public:
  explicit Db(const std::string& path) {
    EXPECT_EQ(sqlite3_open(path.c_str(), &db_), SQLITE_OK);
    sqlite3_busy_timeout(db_, 5000);
    EXPECT_TRUE(Exec(db_, "PRAGMA journal_mode = WAL").ok());
  }
  ~Db() { sqlite3_close(db_); }
  Db(const Db&) = delete;
  Db& operator=(const Db&) = delete;
  sqlite3* get() { return db_; }
  void Run(const std::string& sql) {
    const Status st = Exec(db_, sql);
    ASSERT_TRUE(st.ok()) << sql << ": " << st.ToString();
  }

 private:
  sqlite3* db_ = nullptr;
};

std::string Bytes(uint64_t seed) {
  std::string out(static_cast<std::size_t>(kChunks * kChunk - 123), '\0');  // last chunk short
  std::mt19937_64 rng(seed);
  for (char& c : out) c = static_cast<char>(rng());
  return out;
}

// Replaces stream ("k", "r") by `bytes` in one write transaction. After a
// delete, SQLite reuses the stream id and the chunk rowids, so a connection
// with a newer snapshot finds different bytes under the very same row ids.
void Replace(Db& writer, const std::string& bytes) {
  writer.Run("BEGIN IMMEDIATE");
  ASSERT_TRUE(DeleteStreams(writer.get(), "k", "").ok());
  ASSERT_TRUE(WriteStream(writer.get(), "k", "r", bytes.data(), bytes.size(), kChunk, {}).ok());
  writer.Run("COMMIT");
}

StreamInfo Find(Db& db) {
  StatusOr<std::optional<StreamInfo>> info = FindStream(db.get(), "k", "r");
  EXPECT_TRUE(info.ok() && info->has_value());
  return info.ok() && info->has_value() ? **info : StreamInfo{};
}

class ChunkedStream : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(CreateOrMigrate(writer_.get(), kChunk).ok());
    Replace(writer_, v1_);
  }
  TempDir dir_;
  Db writer_{dir_.File("s.db")};
  const std::string v1_ = Bytes(1), v2_ = Bytes(2);
};

TEST_F(ChunkedStream, HelpersShareTheReadAndEveryChunkIsVerifiedOnce) {
  Db main(dir_.File("s.db")), h1(dir_.File("s.db")), h2(dir_.File("s.db"));
  for (Db* d : {&main, &h1, &h2}) d->Run("BEGIN");
  const StreamInfo info = Find(main);
  std::string out(v1_.size(), '\0');
  std::mutex mu;
  std::condition_variable cv;
  std::vector<int> seen(kChunks, 0);
  std::set<std::thread::id> threads;
  auto observe = [&](int64_t seq) {
    std::unique_lock<std::mutex> l(mu);
    ++seen[static_cast<std::size_t>(seq)];
    threads.insert(std::this_thread::get_id());
    cv.notify_all();
    // Whoever reads a chunk waits until a second thread has read one, so
    // the split happens however the threads are scheduled: waiting in the
    // caller only was not enough, as a helper could read every chunk before
    // the caller claimed one (seen in CI). Bounded: never hangs.
    cv.wait_for(l, std::chrono::seconds(10), [&] { return threads.size() > 1; });
  };
  sqlite3* helpers[] = {h1.get(), h2.get()};
  const Status st = ReadStream(main.get(), info, out.data(), observe, helpers);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_TRUE(out == v1_);
  EXPECT_EQ(seen, std::vector<int>(kChunks, 1));
  EXPECT_GE(threads.size(), 2u);
}

// A write commits between the caller's snapshot and the helpers': the
// helpers see new bytes under the same row ids, every chunk they read fails
// its check, and the caller reads those again. The result is the caller's
// version, whole, and not a (false) DATA_LOSS.
TEST_F(ChunkedStream, AHelperWithANewerSnapshotIsOverruledByTheCaller) {
  Db main(dir_.File("s.db")), helper(dir_.File("s.db"));
  main.Run("BEGIN");
  const StreamInfo info = Find(main);  // the caller's snapshot: v1
  Replace(writer_, v2_);
  helper.Run("BEGIN");
  const StreamInfo newer = Find(helper);  // the helper's snapshot: v2, same ids
  ASSERT_EQ(newer.id, info.id);
  ASSERT_NE(newer.xxh3, info.xxh3);
  std::string out(v1_.size(), '\0');
  std::mutex mu;
  std::vector<int> seen(kChunks, 0);
  std::set<std::thread::id> threads;
  auto observe = [&](int64_t seq) {
    std::lock_guard<std::mutex> l(mu);
    ++seen[static_cast<std::size_t>(seq)];
    threads.insert(std::this_thread::get_id());
  };
  sqlite3* helpers[] = {helper.get()};
  const Status st = ReadStream(main.get(), info, out.data(), observe, helpers);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_TRUE(out == v1_);
  EXPECT_EQ(seen, std::vector<int>(kChunks, 1));
  EXPECT_EQ(threads, std::set<std::thread::id>{std::this_thread::get_id()});
}

TEST_F(ChunkedStream, DamageIsDataLossWhicheverThreadReadsIt) {
  // Overwrite the middle of chunk 30 in place, leaving its checksum.
  writer_.Run(
      "UPDATE chunks SET data = substr(data, 1, 999) || x'00' || substr(data, 1001) "
      "WHERE seq = 30");
  Db main(dir_.File("s.db")), helper(dir_.File("s.db"));
  for (Db* d : {&main, &helper}) d->Run("BEGIN");
  const StreamInfo info = Find(main);
  std::string out(v1_.size(), '\0');
  sqlite3* helpers[] = {helper.get()};
  const Status st = ReadStream(main.get(), info, out.data(), {}, helpers);
  EXPECT_EQ(st.code(), StatusCode::kDataLoss) << st.ToString();
  EXPECT_NE(st.message().find("chunk 30"), std::string::npos) << st.ToString();
}

TEST_F(ChunkedStream, AChunkListThatDisagreesWithTheStreamChecksumIsDataLoss) {
  // Two chunks swapped, each with its own (valid) checksum: only the stream
  // checksum over the list notices.
  writer_.Run(
      "UPDATE chunks SET seq = -1 WHERE seq = 3; UPDATE chunks SET seq = 3 WHERE seq = 4; "
      "UPDATE chunks SET seq = 4 WHERE seq = -1;");
  Db main(dir_.File("s.db"));
  main.Run("BEGIN");
  std::string out(v1_.size(), '\0');
  const Status st = ReadStream(main.get(), Find(main), out.data(), {});
  EXPECT_EQ(st.code(), StatusCode::kDataLoss) << st.ToString();
  EXPECT_NE(st.message().find("stream checksum"), std::string::npos) << st.ToString();
}

}  // namespace
}  // namespace relight::storage::internal
