// SqliteSceneStore: the SceneStore in one embedded SQLite database file.
//
// Layout and guarantees (docs/storage.md): WAL mode, 64 KiB pages; every
// stream is split into chunk rows of about 1 MiB, each with an XXH3-64
// checksum, and every stream carries a checksum over its chunks' checksums;
// each half of a record (scene, factor, each resource) carries a manifest
// checksum over its streams; a half is written in one BEGIN IMMEDIATE
// transaction, so after a crash it is whole or absent. Reads stream chunk
// rows straight into the destinations the caller's FactorSink or
// ResourceSink allocates (sqlite3_blob_read into a HugeBuffer, say; no
// second full copy) and verify every checksum before returning OK.
//
// Thread safety: thread-safe (see SceneStore). One write connection guarded by
// a mutex, and a pool of read connections (one per concurrent reader, up to
// Options::max_readers; further readers wait for a free one). A factor read
// also borrows idle pooled connections, if there are any, to read its large
// arrays on several threads (Options::read_threads).
//
// Processes: by default Open takes an exclusive advisory lock (flock) on
// "<path>-lock", so a second process opening the same cache fails at once
// with FAILED_PRECONDITION instead of sharing it (pins and the pending
// last-used times are per process). With exclusive_process = false several
// processes may share the file: SQLite's own locking keeps it consistent, and
// a writer that cannot get the write lock within busy_timeout_ms fails with
// UNAVAILABLE.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "server/common/mutex.h"
#include "server/common/status.h"
#include "storage/scene_store.h"

struct sqlite3;

namespace relight::storage {
namespace internal {
enum class Half : int;  // storage/chunked_stream.h
struct StreamInfo;      // storage/chunked_stream.h
}  // namespace internal

// Observation points inside the store, for tests and benchmarks (crash
// injection, readers racing writers, timing). Called on the thread doing the
// work: AfterChunkRead of a large stream of a factor or resource may run on
// several reading threads at once (Options::read_threads). A read hook runs with no store
// lock held. A write hook runs inside
// the write transaction, holding only the writer lock: it may read from the
// store (a read never needs the writer unless it finds damage), but must not
// write, which would deadlock.
class StoreHooks {
 public:
  virtual ~StoreHooks() = default;
  // Inside the write transaction, after chunk `seq` of stream `role` of
  // `key` was inserted.
  virtual void AfterChunkWritten(std::string_view key, std::string_view role, int64_t seq) {
    (void)key, (void)role, (void)seq;
  }
  // Inside the write transaction, just before COMMIT.
  virtual void BeforeCommit(std::string_view key) { (void)key; }
  // Inside a read transaction, after chunk `seq` was read and verified.
  virtual void AfterChunkRead(std::string_view key, std::string_view role, int64_t seq) {
    (void)key, (void)role, (void)seq;
  }
};

class SqliteSceneStore final : public SceneStore {
 public:
  struct Options {
    // Size budget: after each write the sum of records' total_bytes() is at
    // most this; least-recently-used unpinned records are evicted to make
    // room. 0 = unlimited.
    int64_t budget_bytes = 0;
    // Hard cap on the database file (PRAGMA max_page_count on the writer);
    // a write that would exceed it fails with RESOURCE_EXHAUSTED. 0 = none.
    int64_t max_file_bytes = 0;
    int64_t chunk_bytes = int64_t{1} << 20;  // chunk row payload size
    int busy_timeout_ms = 5000;              // waits on another writer/process
    int max_readers = 8;                     // read connections in the pool
    // Threads that read one factor's (or resource's) large streams: the caller's plus helpers
    // on idle pooled connections (never more than are idle or can be opened
    // under max_readers; a busy pool just means fewer). 0 = the number of
    // hardware threads, at most 4; 1 = no helpers.
    int read_threads = 0;
    bool sync = true;               // synchronous=FULL: a returned write survives power loss
    bool exclusive_process = true;  // see the class comment
    std::string vfs;                // SQLite VFS name ("" = default); tests wrap it
    StoreHooks* hooks = nullptr;    // not owned; must outlive the store
  };

  // Opens the cache at `path`, creating the file with the current schema if
  // it is missing, and migrating an older schema forward (in one
  // transaction). On success the store is ready. Errors:
  //   FAILED_PRECONDITION if another process holds the cache (see above), or
  //     the file's schema version is newer than this binary knows (it is left
  //     untouched);
  //   DATA_LOSS if the file is not a SQLite database or is corrupt;
  //   UNAVAILABLE if the file cannot be opened or stays locked.
  static StatusOr<std::unique_ptr<SqliteSceneStore>> Open(const std::string& path,
                                                          const Options& options);

  ~SqliteSceneStore() override;

  // Threads a factor read uses (Options::read_threads, 0 resolved).
  int read_threads() const { return read_threads_; }

  // The schema version this binary writes (PRAGMA user_version).
  static constexpr int kSchemaVersion = 6;

  // The FactorSummary::format_version the schema 4 migration gives factor
  // halves written before it (schemas 2 and 3), whose streams were laid out
  // by the storage of those days; the codec knows that layout by this value.
  static constexpr uint32_t kLegacyFactorFormat = 2;

  Status PutScene(std::string_view key, std::string_view name,
                  std::span<const StreamRef> streams) override;
  Status PutFactor(std::string_view key, const FactorSummary& summary,
                   std::span<const StreamRef> streams) override;
  Status PutResource(std::string_view key, std::string_view resource,
                     const ResourceSummary& summary, std::span<const StreamRef> streams) override;
  StatusOr<StoredScene> GetScene(std::string_view key) override;
  Status GetFactor(std::string_view key, FactorSink& sink) override;
  StatusOr<StoredResource> GetResource(std::string_view key, std::string_view resource) override;
  Status GetResource(std::string_view key, std::string_view resource, ResourceSink& sink) override;
  Status DropFactor(std::string_view key, const Status& reason) override;
  Status DropResource(std::string_view key, std::string_view resource,
                      const Status& reason) override;
  Status DropRecord(std::string_view key, const Status& reason) override;
  StatusOr<SceneInfo> Stat(std::string_view key) override;
  StatusOr<std::vector<SceneInfo>> List() override;
  StatusOr<std::vector<ResourceInfo>> ListResources(std::string_view key) override;
  Status Delete(std::string_view key) override;
  Status DeleteResource(std::string_view key, std::string_view resource) override;
  StatusOr<int64_t> TotalBytes() override;

  // Writes pending last-used times (reads record them in memory, so a reader
  // never waits for the writer) and checkpoints the WAL into the main file.
  // Also done by every write and by the destructor.
  Status Flush();

  // Rows of the quarantine log (key, time, reason) written when a damaged
  // record was dropped; for operators and tests.
  struct QuarantineEntry {
    std::string key;
    int64_t unix_ms = 0;
    std::string reason;
  };
  StatusOr<std::vector<QuarantineEntry>> QuarantineLog();

 private:
  class Conn;
  class ReadLease;
  struct Touch {
    int64_t unix_ms;
    int64_t seq;
  };

  SqliteSceneStore(std::string path, Options options);

  // A pooled read connection: an idle one, or a new one while fewer than
  // max_readers are open; else waits for one, or with wait = false returns
  // nullptr at once.
  StatusOr<Conn*> AcquireReader(bool wait = true) EXCLUDES(mu_);
  void ReleaseReader(Conn* conn) EXCLUDES(mu_);
  void Pin(const std::string& key) EXCLUDES(mu_);
  void Unpin(const std::string& key) EXCLUDES(mu_);
  void RecordTouch(const std::string& key) EXCLUDES(mu_);
  // A reader can be had now (an idle one, or room for a new one).
  bool ReaderFreeLocked() const REQUIRES(mu_);

  // Writer-side helpers, inside a transaction. Lock order: write_mu_, then
  // mu_ (taken briefly inside them, never across an SQLite call).
  Status ApplyTouchesLocked() REQUIRES(write_mu_) EXCLUDES(mu_);
  Status EvictForLocked(const std::string& keep, int64_t incoming_bytes) REQUIRES(write_mu_)
      EXCLUDES(mu_);
  // Deletes one half of `key`: the factor half (the row stays, without it),
  // the resource `resource` (Half::kResource), or with Half::kScene the whole
  // record, every resource included (a record without its scene half does
  // not exist).
  Status DeleteLocked(const std::string& key, internal::Half half, std::string_view resource = {})
      REQUIRES(write_mu_);
  // Drops a damaged half (kScene: the record; kResource: the resource
  // `resource`) after a failed read, logging why (takes write_mu_).
  // NOT_FOUND if the record is absent.
  Status Quarantine(const std::string& key, internal::Half half, std::string_view resource,
                    const Status& why) EXCLUDES(write_mu_);
  // The bytes `key`'s record keeps besides its `half` (kFactor, or kResource
  // `resource`): what the budget must hold with the half about to be
  // written. NOT_FOUND without a scene half. REQUIRES: inside a transaction.
  StatusOr<int64_t> BytesBesidesLocked(const std::string& key, internal::Half half,
                                       std::string_view resource) REQUIRES(write_mu_);
  // Writes the streams of one half (of the resource `resource`; "" for the
  // scene and factor halves) and returns its manifest checksum.
  // REQUIRES: inside a transaction.
  StatusOr<uint64_t> WriteHalfLocked(const std::string& key, std::string_view resource,
                                     std::span<const StreamRef> streams) REQUIRES(write_mu_);
  // The write frame PutFactor and PutResource share: in one write
  // transaction (takes write_mu_), applies pending touches, finds the bytes
  // the record keeps besides the half (NOT_FOUND without a scene half), runs
  // `check` (may be empty), deletes the stored half, makes room for `bytes`
  // (EvictForLocked, never `key`), writes `streams`, runs `mark` with their
  // manifest to record the half in the row, and records the use. Any error
  // rolls it all back. The callbacks get the write connection.
  Status ReplaceHalf(const std::string& key, internal::Half half, std::string_view resource,
                     std::span<const StreamRef> streams, int64_t bytes,
                     const std::function<Status(sqlite3* db)>& check,
                     const std::function<Status(sqlite3* db, uint64_t manifest)>& mark)
      EXCLUDES(write_mu_);
  // Reads `streams` (listed on `conn`, inside its read transaction) into the
  // destinations `allocate` returns, a stream's chunks on several threads
  // when it is large (helpers on idle pooled connections; GetFactor and
  // GetResource). `allocate` returning nullptr is INTERNAL.
  Status ReadStreamsInto(
      Conn& conn, const std::string& key, std::span<const internal::StreamInfo> streams,
      const std::function<StatusOr<void*>(const internal::StreamInfo&)>& allocate) EXCLUDES(mu_);
  // The shared frame of GetScene, GetFactor and GetResource: pins `key` (eviction skips
  // it), opens a read transaction on a pooled connection, checks the scene
  // row exists (NOT_FOUND otherwise), runs read(conn, row), unpins, and
  // records the use when the read succeeded.
  template <typename R, typename Fn>
  StatusOr<R> ReadPinned(const std::string& key, Fn&& read);

  // Constant after construction.
  const std::string path_;
  const Options options_;
  const int read_threads_;
  int lock_fd_ = -1;

  Mutex write_mu_ ACQUIRED_BEFORE(mu_);  // serializes writes
  std::unique_ptr<Conn> writer_ GUARDED_BY(write_mu_);

  Mutex mu_;  // never held across SQLite calls
  CondVar reader_free_;
  std::vector<std::unique_ptr<Conn>> idle_readers_ GUARDED_BY(mu_);
  int open_readers_ GUARDED_BY(mu_) = 0;
  std::map<std::string, int, std::less<>> pins_ GUARDED_BY(mu_);
  std::map<std::string, Touch, std::less<>> pending_touches_ GUARDED_BY(mu_);
  int64_t next_seq_ GUARDED_BY(mu_) = 1;
};

}  // namespace relight::storage
