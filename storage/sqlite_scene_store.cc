#include "storage/sqlite_scene_store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <functional>
#include <new>
#include <optional>
#include <set>
#include <thread>

#include "server/common/check.h"
#include "storage/chunked_stream.h"
#include "storage/schema.h"
#include "storage/sqlite_db.h"
#include "storage/vfs_shim.h"

namespace relight::storage {

using internal::Exec;
using internal::Half;
using internal::QueryInt;
using internal::SqlStatus;
using internal::Stmt;

static_assert(SqliteSceneStore::kSchemaVersion == internal::kCurrentSchemaVersion);
static_assert(SqliteSceneStore::kLegacyFactorFormat == internal::kLegacyFactorFormat);

std::string SceneInfo::ToString() const {
  std::string out =
      "scene " + key + " \"" + name + "\": " + std::to_string(total_bytes()) + " bytes" +
      (has_factor
           ? ", factored (" + std::to_string(num_patches) + " patches, format " +
                 std::to_string(factor_format) + ", kind " + std::to_string(factor_kind) + ")"
           : ", no factor");
  if (resources.empty()) return out + ", no resources";
  for (std::size_t i = 0; i < resources.size(); ++i) {
    const ResourceInfo& r = resources[i];
    out += (i == 0 ? ", resources " : ", ") + r.name + " version " +
           std::to_string(r.summary.version) + " (format " +
           std::to_string(r.summary.format_version) + ", " + std::to_string(r.bytes) + " bytes)";
  }
  return out;
}

const ResourceInfo* FindResource(const SceneInfo& info, std::string_view name) {
  for (const ResourceInfo& r : info.resources) {
    if (r.name == name) return &r;
  }
  return nullptr;
}

namespace {

int64_t NowUnixMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

Status ValidateKey(std::string_view key) {
  if (key.empty() || key.size() > 256) {
    return InvalidArgumentError("scene key must have 1 to 256 characters, has " +
                                std::to_string(key.size()));
  }
  for (char c : key) {
    const bool ok = (c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    c == '.' || c == '_' || c == '-';
    if (!ok) return InvalidArgumentError("scene key has a character outside [0-9A-Za-z._-]");
  }
  return OkStatus();
}

Status ValidateResourceName(std::string_view name) {
  if (name.empty() || name.size() > 200) {
    return InvalidArgumentError("resource name must have 1 to 200 characters, has " +
                                std::to_string(name.size()));
  }
  for (char c : name) {
    const bool ok = (c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    c == '.' || c == '_' || c == ':' || c == '/' || c == '-';
    if (!ok) {
      return InvalidArgumentError("resource name " + std::string(name) +
                                  " has a character outside [0-9A-Za-z._:/-]");
    }
  }
  return OkStatus();
}

Status ValidateKeyAndResource(std::string_view key, std::string_view resource) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key));
  return ValidateResourceName(resource);
}

Half HalfOf(StreamKind kind) {
  switch (kind) {
    case StreamKind::kScene:
    case StreamKind::kPatches:
      return Half::kScene;
    case StreamKind::kFactor:
    case StreamKind::kResponses:
      return Half::kFactor;
    case StreamKind::kResource:
      return Half::kResource;
  }
  return Half::kScene;  // unreachable for a valid kind; ValidateStreams checks
}

bool ValidKind(StreamKind kind) {
  const int k = static_cast<int>(kind);
  return k >= 0 && k <= static_cast<int>(StreamKind::kResource);
}

// Roles, kinds and uniqueness of the streams of one half.
Status ValidateStreams(std::span<const StreamRef> streams, Half half) {
  std::set<std::string_view> roles;
  for (const StreamRef& s : streams) {
    if (s.role.empty() || s.role.size() > 128) {
      return InvalidArgumentError("stream role must have 1 to 128 characters, has " +
                                  std::to_string(s.role.size()));
    }
    for (char c : s.role) {
      const bool ok = (c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                      c == '.' || c == '_' || c == '-' || c == '/';
      if (!ok) return InvalidArgumentError("stream role " + s.role + " has a bad character");
    }
    if (!ValidKind(s.kind)) {
      return InvalidArgumentError("stream " + s.role + " has an unknown kind " +
                                  std::to_string(static_cast<int>(s.kind)));
    }
    if (HalfOf(s.kind) != half) {
      return InvalidArgumentError("stream " + s.role + " is of another half's kind");
    }
    if (!roles.insert(s.role).second) {
      return InvalidArgumentError("stream role " + s.role + " is repeated");
    }
  }
  return OkStatus();
}

int64_t BytesOfKind(std::span<const StreamRef> streams, StreamKind kind) {
  int64_t bytes = 0;
  for (const StreamRef& s : streams) {
    if (s.kind == kind) bytes += static_cast<int64_t>(s.bytes.size());
  }
  return bytes;
}

constexpr const char* kInfoColumns =
    "key, name, created_unix_ms, last_used_unix_ms, scene_bytes, patch_bytes, factor_bytes, "
    "response_bytes, has_factor, num_patches, factor_kind, lru_seq, factor_format, "
    "scene_manifest, factor_manifest";

// The SQL sum of a record's byte counts (SceneInfo::total_bytes()), on a
// scenes row: its resources' bytes are in their own rows.
constexpr const char* kTotalBytes =
    "scene_bytes + patch_bytes + factor_bytes + response_bytes + (SELECT coalesce(sum(bytes), 0) "
    "FROM resources WHERE resources.scene_key = scenes.key)";

constexpr const char* kResourceColumns = "scene_key, name, format, version, bytes, manifest";

// A scenes row with its resources, and the manifests that SceneInfo does not
// report.
struct Row {
  SceneInfo info;
  uint64_t scene_manifest = 0, factor_manifest = 0;
  std::vector<uint64_t> resource_manifests;  // of info.resources, in that order
};

ResourceInfo ResourceFromRow(const Stmt& s) {
  return {
      s.Text(1), {static_cast<uint32_t>(s.Int(2)), std::bit_cast<uint64_t>(s.Int(3))}, s.Int(4)};
}

// Appends a resource to `info`, keeping resource_bytes their sum.
void AddResource(SceneInfo* info, ResourceInfo r) {
  info->resource_bytes += r.bytes;
  info->resources.push_back(std::move(r));
}

SceneInfo InfoFromRow(const Stmt& s) {
  SceneInfo i;
  i.key = s.Text(0);
  i.name = s.Text(1);
  i.created_unix_ms = s.Int(2);
  i.last_used_unix_ms = s.Int(3);
  i.scene_bytes = s.Int(4);
  i.patch_bytes = s.Int(5);
  i.factor_bytes = s.Int(6);
  i.response_bytes = s.Int(7);
  i.has_factor = s.Int(8) != 0;
  i.num_patches = static_cast<int>(s.Int(9));
  i.factor_kind = static_cast<int>(s.Int(10));
  i.factor_format = static_cast<uint32_t>(s.Int(12));
  return i;
}

}  // namespace

// One SQLite connection; used by one thread at a time.
class SqliteSceneStore::Conn {
 public:
  explicit Conn(sqlite3* db) : db_(db) {}
  ~Conn() { sqlite3_close_v2(db_); }
  Conn(const Conn&) = delete;
  Conn& operator=(const Conn&) = delete;
  sqlite3* db() { return db_; }

  static StatusOr<std::unique_ptr<Conn>> Open(const std::string& path, const Options& o,
                                              bool writer) {
    RELIGHT_ASSIGN_OR_RETURN(const std::string vfs, internal::ShimVfs(o.vfs));
    sqlite3* db = nullptr;
    const int flags =
        SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX | (writer ? SQLITE_OPEN_CREATE : 0);
    const int rc = sqlite3_open_v2(path.c_str(), &db, flags, vfs.c_str());
    auto conn = std::make_unique<Conn>(db);  // closes db on every path
    if (rc != SQLITE_OK) return SqlStatus(db, rc, "open " + path);
    sqlite3_extended_result_codes(db, 1);
    sqlite3_busy_timeout(db, o.busy_timeout_ms);
    // The first read of the header: a file that is not a database fails here.
    RELIGHT_ASSIGN_OR_RETURN(const int64_t pages, QueryInt(db, "PRAGMA page_count"));
    // 64 KiB pages (the maximum): a 1 MiB chunk spans 17 pages instead of 257,
    // fewer overflow-chain hops per byte. Only effective before the first table.
    if (pages == 0) RELIGHT_RETURN_IF_ERROR(Exec(db, "PRAGMA page_size = 65536"));
    {
      RELIGHT_ASSIGN_OR_RETURN(Stmt s, Stmt::Prepare(db, "PRAGMA journal_mode = WAL"));
      RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("journal_mode"));
      if (!row || s.Text(0) != "wal") {
        return UnavailableError("cannot switch " + path + " to WAL mode (got " +
                                (row ? s.Text(0) : std::string("nothing")) + ")");
      }
    }
    RELIGHT_RETURN_IF_ERROR(
        Exec(db, std::string("PRAGMA synchronous = ") + (o.sync ? "FULL" : "NORMAL")));
    // After a checkpoint the WAL is truncated to this size, so one 800 MB
    // factor does not leave an 800 MB -wal file behind.
    RELIGHT_RETURN_IF_ERROR(Exec(db, "PRAGMA journal_size_limit = 67108864"));
    RELIGHT_RETURN_IF_ERROR(Exec(db, "PRAGMA cache_size = -16384"));  // 16 MiB per connection
    // Debian builds SQLite with SECURE_DELETE on: deleting an 800 MB factor
    // would then write 800 MB of zeros. Cache contents are not secret.
    RELIGHT_RETURN_IF_ERROR(Exec(db, "PRAGMA secure_delete = OFF"));
    if (writer && o.max_file_bytes > 0) {
      RELIGHT_ASSIGN_OR_RETURN(const int64_t page_size, QueryInt(db, "PRAGMA page_size"));
      RELIGHT_RETURN_IF_ERROR(
          Exec(db, "PRAGMA max_page_count = " +
                       std::to_string(std::max<int64_t>(1, o.max_file_bytes / page_size))));
    }
    return conn;
  }

 private:
  sqlite3* db_;
};

// A read connection held for the duration of one read, with its read
// transaction (one WAL snapshot: a concurrent write is invisible until the
// next read). Returned to the pool on destruction.
class SqliteSceneStore::ReadLease {
 public:
  ReadLease(SqliteSceneStore* store, Conn* conn) : store_(store), conn_(conn) {}
  ~ReadLease() {
    if (in_txn_) (void)Exec(conn_->db(), "COMMIT");
    store_->ReleaseReader(conn_);
  }
  ReadLease(const ReadLease&) = delete;
  ReadLease& operator=(const ReadLease&) = delete;
  Status Begin() {
    RELIGHT_RETURN_IF_ERROR(Exec(conn_->db(), "BEGIN"));
    in_txn_ = true;
    return OkStatus();
  }
  // Begin, and take the snapshot now rather than at the first real read.
  Status BeginSnapshot() {
    RELIGHT_RETURN_IF_ERROR(Begin());
    return QueryInt(conn_->db(), "PRAGMA schema_version").status();
  }
  Conn& conn() { return *conn_; }

 private:
  SqliteSceneStore* store_;
  Conn* conn_;
  bool in_txn_ = false;
};

SqliteSceneStore::SqliteSceneStore(std::string path, Options options)
    : path_(std::move(path)),
      options_(std::move(options)),
      read_threads_(options_.read_threads > 0
                        ? options_.read_threads
                        : std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, 4)) {
}

SqliteSceneStore::~SqliteSceneStore() {
  (void)Flush();
  {
    MutexLock l(&mu_);
    idle_readers_.clear();
  }
  writer_.reset();
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the flock
}

StatusOr<std::unique_ptr<SqliteSceneStore>> SqliteSceneStore::Open(const std::string& path,
                                                                   const Options& options) {
  if (options.chunk_bytes <= 0 || options.chunk_bytes > (int64_t{256} << 20)) {
    return InvalidArgumentError("chunk_bytes must be in (0, 256 MiB]");
  }
  if (options.max_readers < 1) return InvalidArgumentError("max_readers must be >= 1");
  if (options.read_threads < 0) return InvalidArgumentError("read_threads must be >= 0");
  std::unique_ptr<SqliteSceneStore> store(new SqliteSceneStore(path, options));
  if (options.exclusive_process) {
    const std::string lock_path = path + "-lock";
    store->lock_fd_ = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (store->lock_fd_ < 0) {
      return UnavailableError("cannot open " + lock_path + ": " + std::strerror(errno));
    }
    if (::flock(store->lock_fd_, LOCK_EX | LOCK_NB) != 0) {
      const int err = errno;
      if (err == EWOULDBLOCK) {
        return FailedPreconditionError("scene cache " + path + " is in use by another process (" +
                                       lock_path + " is locked)");
      }
      return UnavailableError("cannot lock " + lock_path + ": " + std::strerror(err));
    }
  }
  // Nothing else can reach the store yet; the locks are taken so the
  // analysis sees the members accessed as they always are.
  MutexLock w(&store->write_mu_);
  RELIGHT_ASSIGN_OR_RETURN(store->writer_, Conn::Open(path, options, /*writer=*/true));
  RELIGHT_RETURN_IF_ERROR(internal::CreateOrMigrate(store->writer_->db(), options.chunk_bytes));
  RELIGHT_ASSIGN_OR_RETURN(
      const int64_t max_seq,
      QueryInt(store->writer_->db(), "SELECT coalesce(max(lru_seq), 0) FROM scenes"));
  MutexLock l(&store->mu_);
  store->next_seq_ = max_seq + 1;
  return store;
}

StatusOr<SqliteSceneStore::Conn*> SqliteSceneStore::AcquireReader(bool wait) {
  {
    MutexLock l(&mu_);
    if (!wait && !ReaderFreeLocked()) return nullptr;
    while (!ReaderFreeLocked()) reader_free_.Wait(&mu_);
    if (!idle_readers_.empty()) {
      Conn* c = idle_readers_.back().release();
      idle_readers_.pop_back();
      return c;
    }
    ++open_readers_;
  }
  StatusOr<std::unique_ptr<Conn>> c = Conn::Open(path_, options_, /*writer=*/false);
  if (!c.ok()) {
    MutexLock l(&mu_);
    --open_readers_;
    reader_free_.NotifyOne();
    return c.status();
  }
  return c->release();
}

bool SqliteSceneStore::ReaderFreeLocked() const {
  return !idle_readers_.empty() || open_readers_ < options_.max_readers;
}

void SqliteSceneStore::ReleaseReader(Conn* conn) {
  MutexLock l(&mu_);
  idle_readers_.emplace_back(conn);
  reader_free_.NotifyOne();
}

void SqliteSceneStore::Pin(const std::string& key) {
  MutexLock l(&mu_);
  ++pins_[key];
}

void SqliteSceneStore::Unpin(const std::string& key) {
  MutexLock l(&mu_);
  auto it = pins_.find(key);
  if (it != pins_.end() && --it->second == 0) pins_.erase(it);
}

void SqliteSceneStore::RecordTouch(const std::string& key) {
  MutexLock l(&mu_);
  pending_touches_[key] = Touch{NowUnixMs(), next_seq_++};
}

Status SqliteSceneStore::ApplyTouchesLocked() {
  std::map<std::string, Touch, std::less<>> touches;
  {
    MutexLock l(&mu_);
    touches.swap(pending_touches_);
  }
  if (touches.empty()) return OkStatus();
  Status st;
  {
    StatusOr<Stmt> s = Stmt::Prepare(
        writer_->db(), "UPDATE scenes SET last_used_unix_ms = ?, lru_seq = ? WHERE key = ?");
    st = s.status();
    for (auto it = touches.begin(); st.ok() && it != touches.end(); ++it) {
      s->Bind(1, it->second.unix_ms).Bind(2, it->second.seq).Bind(3, it->first);
      st = s->Run("touch");
      s->Reset();
    }
  }
  if (!st.ok()) {  // keep them for the next write; newer touches win
    MutexLock l(&mu_);
    for (auto& [k, t] : touches) pending_touches_.emplace(k, t);
  }
  return st;
}

Status SqliteSceneStore::DeleteLocked(const std::string& key, Half half,
                                      std::string_view resource) {
  sqlite3* db = writer_->db();
  if (half == Half::kFactor) {
    RELIGHT_RETURN_IF_ERROR(internal::DeleteHalfStreams(db, key, Half::kFactor));
    RELIGHT_ASSIGN_OR_RETURN(Stmt s,
                             Stmt::Prepare(db,
                                           "UPDATE scenes SET has_factor = 0, factor_bytes = 0, "
                                           "response_bytes = 0, num_patches = 0, factor_kind = 0, "
                                           "factor_format = 0, factor_manifest = 0 WHERE key = ?"));
    s.Bind(1, key);
    return s.Run("drop factor");
  }
  if (half == Half::kResource) {
    RELIGHT_RETURN_IF_ERROR(internal::DeleteHalfStreams(db, key, Half::kResource, resource));
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s, Stmt::Prepare(db, "DELETE FROM resources WHERE scene_key = ? AND name = ?"));
    s.Bind(1, key).Bind(2, resource);
    return s.Run("drop resource");
  }
  RELIGHT_RETURN_IF_ERROR(internal::DeleteStreams(db, key, ""));
  {
    RELIGHT_ASSIGN_OR_RETURN(Stmt s,
                             Stmt::Prepare(db, "DELETE FROM resources WHERE scene_key = ?"));
    s.Bind(1, key);
    RELIGHT_RETURN_IF_ERROR(s.Run("delete resources"));
  }
  // Last: Delete reads sqlite3_changes of this statement.
  RELIGHT_ASSIGN_OR_RETURN(Stmt s, Stmt::Prepare(db, "DELETE FROM scenes WHERE key = ?"));
  s.Bind(1, key);
  return s.Run("delete scene");
}

Status SqliteSceneStore::EvictForLocked(const std::string& keep, int64_t keep_bytes_after) {
  if (options_.budget_bytes <= 0) return OkStatus();
  if (keep_bytes_after > options_.budget_bytes) {
    return ResourceExhaustedError("record " + keep + " needs " + std::to_string(keep_bytes_after) +
                                  " bytes, more than the cache budget of " +
                                  std::to_string(options_.budget_bytes));
  }
  std::vector<std::pair<std::string, int64_t>> others;  // least recently used first
  {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s, Stmt::Prepare(writer_->db(), std::string("SELECT key, ") + kTotalBytes +
                                                 " FROM scenes WHERE key != ? ORDER BY lru_seq"));
    s.Bind(1, keep);
    for (;;) {
      RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("list for eviction"));
      if (!row) break;
      others.emplace_back(s.Text(0), s.Int(1));
    }
  }
  int64_t total = keep_bytes_after;
  for (const auto& o : others) total += o.second;
  for (const auto& [key, bytes] : others) {
    if (total <= options_.budget_bytes) break;
    {
      MutexLock l(&mu_);
      if (pins_.count(key) != 0) continue;  // being read: not evicted under its reader
    }
    RELIGHT_RETURN_IF_ERROR(DeleteLocked(key, Half::kScene));
    total -= bytes;
  }
  if (total > options_.budget_bytes) {
    return ResourceExhaustedError("cache budget of " + std::to_string(options_.budget_bytes) +
                                  " bytes cannot hold " + keep +
                                  ": the remaining records are being read");
  }
  return OkStatus();
}

namespace {

// Runs `body` in one write transaction (BEGIN IMMEDIATE ... COMMIT) on `db`;
// rolls back on any failure, so the file is as it was before.
Status InWriteTxn(sqlite3* db, StoreHooks* hooks, std::string_view key,
                  const std::function<Status()>& body) {
  RELIGHT_RETURN_IF_ERROR(Exec(db, "BEGIN IMMEDIATE"));
  Status st = body();
  if (st.ok()) {
    if (hooks != nullptr) hooks->BeforeCommit(key);
    st = Exec(db, "COMMIT");
  }
  if (!st.ok() && !sqlite3_get_autocommit(db)) (void)Exec(db, "ROLLBACK");
  return st;
}

}  // namespace

StatusOr<uint64_t> SqliteSceneStore::WriteHalfLocked(const std::string& key,
                                                     std::string_view resource,
                                                     std::span<const StreamRef> streams) {
  sqlite3* db = writer_->db();
  std::vector<internal::StreamInfo> written;
  written.reserve(streams.size());
  for (const StreamRef& s : streams) {
    internal::ChunkObserver obs;
    if (options_.hooks != nullptr) {
      obs = [this, &key, &s](int64_t seq) { options_.hooks->AfterChunkWritten(key, s.role, seq); };
    }
    RELIGHT_ASSIGN_OR_RETURN(
        const uint64_t sum,
        internal::WriteStream(db, key, s.role, s.bytes.data(), s.bytes.size(), options_.chunk_bytes,
                              obs, static_cast<int>(s.kind), resource));
    internal::StreamInfo info;
    info.size_bytes = static_cast<int64_t>(s.bytes.size());
    info.xxh3 = sum;
    info.role = s.role;
    info.kind = static_cast<int>(s.kind);
    written.push_back(std::move(info));
  }
  // The manifest is over the streams in role order, as ListStreams reads them.
  std::sort(written.begin(), written.end(),
            [](const auto& a, const auto& b) { return a.role < b.role; });
  return internal::ManifestChecksum(written);
}

Status SqliteSceneStore::PutScene(std::string_view key_view, std::string_view name,
                                  std::span<const StreamRef> streams) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key_view));
  RELIGHT_RETURN_IF_ERROR(ValidateStreams(streams, Half::kScene));
  const std::string key(key_view);
  MutexLock w(&write_mu_);
  sqlite3* db = writer_->db();
  int64_t seq;
  {
    MutexLock l(&mu_);
    seq = next_seq_++;
  }
  const int64_t now = NowUnixMs();
  return InWriteTxn(db, options_.hooks, key, [&]() -> Status {
    write_mu_.AssertHeld();  // the caller's lock, held across InWriteTxn
    RELIGHT_RETURN_IF_ERROR(ApplyTouchesLocked());
    {
      RELIGHT_ASSIGN_OR_RETURN(
          Stmt up, Stmt::Prepare(db,
                                 "UPDATE scenes SET name = ?, last_used_unix_ms = ?, lru_seq = ? "
                                 "WHERE key = ?"));
      up.Bind(1, name).Bind(2, now).Bind(3, seq).Bind(4, key);
      RELIGHT_RETURN_IF_ERROR(up.Run("update scene"));
      if (sqlite3_changes(db) > 0) return OkStatus();
    }
    const int64_t scene_bytes = BytesOfKind(streams, StreamKind::kScene);
    const int64_t patch_bytes = BytesOfKind(streams, StreamKind::kPatches);
    RELIGHT_RETURN_IF_ERROR(EvictForLocked(key, scene_bytes + patch_bytes));
    {
      RELIGHT_ASSIGN_OR_RETURN(
          Stmt ins, Stmt::Prepare(db,
                                  "INSERT INTO scenes(key, name, created_unix_ms, "
                                  "last_used_unix_ms, lru_seq, scene_bytes, patch_bytes) "
                                  "VALUES(?, ?, ?, ?, ?, ?, ?)"));
      ins.Bind(1, key).Bind(2, name).Bind(3, now).Bind(4, now).Bind(5, seq);
      ins.Bind(6, scene_bytes).Bind(7, patch_bytes);
      RELIGHT_RETURN_IF_ERROR(ins.Run("insert scene"));
    }
    RELIGHT_ASSIGN_OR_RETURN(const uint64_t manifest, WriteHalfLocked(key, "", streams));
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt up, Stmt::Prepare(db, "UPDATE scenes SET scene_manifest = ? WHERE key = ?"));
    up.Bind(1, std::bit_cast<int64_t>(manifest)).Bind(2, key);
    return up.Run("set scene manifest");
  });
}

Status SqliteSceneStore::ReplaceHalf(
    const std::string& key, Half half, std::string_view resource,
    std::span<const StreamRef> streams, int64_t bytes,
    const std::function<Status(sqlite3* db)>& check,
    const std::function<Status(sqlite3* db, uint64_t manifest)>& mark) {
  MutexLock w(&write_mu_);
  sqlite3* db = writer_->db();
  int64_t seq;
  {
    MutexLock l(&mu_);
    seq = next_seq_++;
  }
  const int64_t now = NowUnixMs();
  return InWriteTxn(db, options_.hooks, key, [&]() -> Status {
    write_mu_.AssertHeld();  // the caller's lock, held across InWriteTxn
    RELIGHT_RETURN_IF_ERROR(ApplyTouchesLocked());
    RELIGHT_ASSIGN_OR_RETURN(const int64_t other_halves, BytesBesidesLocked(key, half, resource));
    if (check) RELIGHT_RETURN_IF_ERROR(check(db));
    RELIGHT_RETURN_IF_ERROR(DeleteLocked(key, half, resource));
    RELIGHT_RETURN_IF_ERROR(EvictForLocked(key, other_halves + bytes));
    RELIGHT_ASSIGN_OR_RETURN(const uint64_t manifest, WriteHalfLocked(key, resource, streams));
    RELIGHT_RETURN_IF_ERROR(mark(db, manifest));
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt up,
        Stmt::Prepare(db, "UPDATE scenes SET last_used_unix_ms = ?, lru_seq = ? WHERE key = ?"));
    up.Bind(1, now).Bind(2, seq).Bind(3, key);
    return up.Run("record use");
  });
}

Status SqliteSceneStore::PutFactor(std::string_view key_view, const FactorSummary& summary,
                                   std::span<const StreamRef> streams) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key_view));
  RELIGHT_RETURN_IF_ERROR(ValidateStreams(streams, Half::kFactor));
  const std::string key(key_view);
  const int64_t factor_bytes = BytesOfKind(streams, StreamKind::kFactor);
  const int64_t response_bytes = BytesOfKind(streams, StreamKind::kResponses);
  auto check = [&](sqlite3* db) -> Status {  // the two halves share one role namespace
    RELIGHT_ASSIGN_OR_RETURN(const std::vector<internal::StreamInfo> scene_half,
                             internal::ListStreams(db, key, Half::kScene));
    for (const internal::StreamInfo& s : scene_half) {
      for (const StreamRef& f : streams) {
        if (f.role == s.role) {
          return InvalidArgumentError("stream role " + f.role + " is the scene half's");
        }
      }
    }
    return OkStatus();
  };
  auto mark = [&](sqlite3* db, uint64_t manifest) -> Status {
    RELIGHT_ASSIGN_OR_RETURN(Stmt up,
                             Stmt::Prepare(db,
                                           "UPDATE scenes SET has_factor = 1, factor_bytes = ?, "
                                           "response_bytes = ?, num_patches = ?, factor_kind = ?, "
                                           "factor_format = ?, factor_manifest = ? WHERE key = ?"));
    up.Bind(1, factor_bytes).Bind(2, response_bytes).Bind(3, int64_t{summary.num_patches});
    up.Bind(4, int64_t{summary.kind}).Bind(5, int64_t{summary.format_version});
    up.Bind(6, std::bit_cast<int64_t>(manifest)).Bind(7, key);
    return up.Run("mark factored");
  };
  return ReplaceHalf(key, Half::kFactor, "", streams, factor_bytes + response_bytes, check, mark);
}

StatusOr<int64_t> SqliteSceneStore::BytesBesidesLocked(const std::string& key, Half half,
                                                       std::string_view resource) {
  CHECK(half == Half::kFactor || half == Half::kResource);
  // Besides the factor half: the scene half and every resource (resource ""
  // names none of them); besides a resource: everything but that resource.
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt s, Stmt::Prepare(writer_->db(),
                            "SELECT scene_bytes + patch_bytes + "
                            "(CASE WHEN ?2 THEN 0 ELSE factor_bytes + response_bytes END) + "
                            "(SELECT coalesce(sum(bytes), 0) FROM resources "
                            "WHERE scene_key = ?1 AND name != ?3) FROM scenes WHERE key = ?1"));
  s.Bind(1, key).Bind(2, int64_t{half == Half::kFactor}).Bind(3, resource);
  RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("find scene"));
  if (!row) return NotFoundError("scene " + key + " is not stored; PutScene first");
  return s.Int(0);
}

Status SqliteSceneStore::PutResource(std::string_view key_view, std::string_view resource,
                                     const ResourceSummary& summary,
                                     std::span<const StreamRef> streams) {
  RELIGHT_RETURN_IF_ERROR(ValidateKeyAndResource(key_view, resource));
  RELIGHT_RETURN_IF_ERROR(ValidateStreams(streams, Half::kResource));
  const std::string key(key_view);
  const int64_t bytes = BytesOfKind(streams, StreamKind::kResource);
  auto mark = [&](sqlite3* db, uint64_t manifest) -> Status {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt ins, Stmt::Prepare(db, std::string("INSERT INTO resources(") + kResourceColumns +
                                        ") VALUES(?, ?, ?, ?, ?, ?)"));
    ins.Bind(1, key).Bind(2, resource).Bind(3, int64_t{summary.format_version});
    ins.Bind(4, std::bit_cast<int64_t>(summary.version)).Bind(5, bytes);
    ins.Bind(6, std::bit_cast<int64_t>(manifest));
    return ins.Run("insert resource");
  };
  return ReplaceHalf(key, Half::kResource, resource, streams, bytes, nullptr, mark);
}

Status SqliteSceneStore::DeleteResource(std::string_view key_view, std::string_view resource) {
  RELIGHT_RETURN_IF_ERROR(ValidateKeyAndResource(key_view, resource));
  const std::string key(key_view);
  MutexLock w(&write_mu_);
  sqlite3* db = writer_->db();
  return InWriteTxn(db, options_.hooks, key, [&]() -> Status {
    write_mu_.AssertHeld();  // the caller's lock, held across InWriteTxn
    RELIGHT_RETURN_IF_ERROR(ApplyTouchesLocked());
    {
      RELIGHT_ASSIGN_OR_RETURN(
          Stmt s, Stmt::Prepare(db,
                                "SELECT (SELECT count(*) FROM scenes WHERE key = ?1), "
                                "(SELECT count(*) FROM resources WHERE scene_key = ?1 AND "
                                "name = ?2)"));
      s.Bind(1, key).Bind(2, resource);
      RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("find resource"));
      if (!row || s.Int(0) == 0) return NotFoundError("scene " + key + " is not stored");
      if (s.Int(1) == 0) {
        return NotFoundError("scene " + key + " has no resource " + std::string(resource));
      }
    }
    return DeleteLocked(key, Half::kResource, resource);
  });
}

Status SqliteSceneStore::Quarantine(const std::string& key, Half half, std::string_view resource,
                                    const Status& why) {
  MutexLock w(&write_mu_);
  sqlite3* db = writer_->db();
  return InWriteTxn(db, nullptr, key, [&]() -> Status {
    write_mu_.AssertHeld();  // the caller's lock, held across InWriteTxn
    {
      RELIGHT_ASSIGN_OR_RETURN(Stmt s, Stmt::Prepare(db, "SELECT 1 FROM scenes WHERE key = ?"));
      s.Bind(1, key);
      RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("find scene"));
      if (!row) return NotFoundError("scene " + key + " is not stored");
    }
    RELIGHT_RETURN_IF_ERROR(DeleteLocked(key, half, resource));
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s, Stmt::Prepare(db, "INSERT INTO quarantine(key, unix_ms, reason) VALUES(?, ?, ?)"));
    s.Bind(1, key).Bind(2, NowUnixMs());
    const std::string what = half == Half::kFactor ? "factor dropped: "
                             : half == Half::kResource
                                 ? "resource " + std::string(resource) + " dropped: "
                                 : "record dropped: ";
    s.Bind(3, what + why.ToString());
    return s.Run("log quarantine");
  });
}

Status SqliteSceneStore::DropFactor(std::string_view key, const Status& reason) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key));
  return Quarantine(std::string(key), Half::kFactor, "", reason);
}

Status SqliteSceneStore::DropResource(std::string_view key, std::string_view resource,
                                      const Status& reason) {
  RELIGHT_RETURN_IF_ERROR(ValidateKeyAndResource(key, resource));
  return Quarantine(std::string(key), Half::kResource, resource, reason);
}

Status SqliteSceneStore::DropRecord(std::string_view key, const Status& reason) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key));
  return Quarantine(std::string(key), Half::kScene, "", reason);
}

namespace {

StatusOr<std::optional<Row>> ReadRow(sqlite3* db, std::string_view key) {
  std::optional<Row> out;
  {
    RELIGHT_ASSIGN_OR_RETURN(Stmt s, Stmt::Prepare(db, std::string("SELECT ") + kInfoColumns +
                                                           " FROM scenes WHERE key = ?"));
    s.Bind(1, key);
    RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("read scene row"));
    if (!row) return out;
    out = Row{
        InfoFromRow(s), std::bit_cast<uint64_t>(s.Int(13)), std::bit_cast<uint64_t>(s.Int(14)), {}};
  }
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt s, Stmt::Prepare(db, std::string("SELECT ") + kResourceColumns +
                                    " FROM resources WHERE scene_key = ? ORDER BY name"));
  s.Bind(1, key);
  for (;;) {
    RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("read resource rows"));
    if (!row) break;
    AddResource(&out->info, ResourceFromRow(s));
    out->resource_manifests.push_back(std::bit_cast<uint64_t>(s.Int(5)));
  }
  return out;
}

// The stream rows of a half (with Half::kResource: of the row's resource
// `resource`, an index into info.resources), checked against the row's
// manifest and byte counts before any chunk is read.
StatusOr<std::vector<internal::StreamInfo>> ListHalf(sqlite3* db, const Row& row, Half half,
                                                     std::size_t resource = 0) {
  const SceneInfo& i = row.info;
  const ResourceInfo* res = half == Half::kResource ? &i.resources[resource] : nullptr;
  RELIGHT_ASSIGN_OR_RETURN(std::vector<internal::StreamInfo> streams,
                           internal::ListStreams(db, i.key, half, res ? res->name : ""));
  const uint64_t want = half == Half::kFactor     ? row.factor_manifest
                        : half == Half::kResource ? row.resource_manifests[resource]
                                                  : row.scene_manifest;
  const std::string name = half == Half::kFactor     ? "factor"
                           : half == Half::kResource ? "resource " + res->name
                                                     : "scene";
  if (internal::ManifestChecksum(streams) != want) {
    return DataLossError(name + " streams do not match the record's manifest");
  }
  int64_t bytes[5] = {0, 0, 0, 0, 0};
  for (const internal::StreamInfo& s : streams) {
    if (s.kind < 0 || s.kind > 4 || (res != nullptr) != (s.kind == 4)) {
      return DataLossError("stream " + s.role + " of the " + name + " has a bad kind " +
                           std::to_string(s.kind));
    }
    bytes[s.kind] += s.size_bytes;
  }
  const bool sizes_ok = half == Half::kFactor
                            ? bytes[2] == i.factor_bytes && bytes[3] == i.response_bytes
                        : res != nullptr ? bytes[4] == res->bytes
                                         : bytes[0] == i.scene_bytes && bytes[1] == i.patch_bytes;
  if (!sizes_ok) return DataLossError(name + " stream sizes disagree with the record's row");
  return streams;
}

// Reads every stream of `streams` into a string, by role.
StatusOr<std::map<std::string, std::string, std::less<>>> ReadStreamsToStrings(
    sqlite3* db, std::span<const internal::StreamInfo> streams, StoreHooks* hooks,
    const std::string& key) {
  std::map<std::string, std::string, std::less<>> out;
  for (const internal::StreamInfo& s : streams) {
    internal::ChunkObserver obs;
    if (hooks != nullptr) {
      obs = [hooks, &key, &s](int64_t seq) { hooks->AfterChunkRead(key, s.role, seq); };
    }
    std::string bytes(static_cast<std::size_t>(s.size_bytes), '\0');
    RELIGHT_RETURN_IF_ERROR(internal::ReadStream(db, s, bytes.data(), obs));
    out.emplace(s.role, std::move(bytes));
  }
  return out;
}

}  // namespace

template <typename R, typename Fn>
StatusOr<R> SqliteSceneStore::ReadPinned(const std::string& key, Fn&& read) {
  Pin(key);
  StatusOr<R> result = [&]() -> StatusOr<R> {
    RELIGHT_ASSIGN_OR_RETURN(Conn * conn, AcquireReader());
    ReadLease lease(this, conn);
    RELIGHT_RETURN_IF_ERROR(lease.Begin());
    RELIGHT_ASSIGN_OR_RETURN(const std::optional<Row> row, ReadRow(conn->db(), key));
    if (!row) return NotFoundError("scene " + key + " is not stored");
    return read(*conn, *row);
  }();
  Unpin(key);
  if (result.ok()) RecordTouch(key);
  return result;
}

StatusOr<StoredScene> SqliteSceneStore::GetScene(std::string_view key_view) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key_view));
  const std::string key(key_view);
  StatusOr<StoredScene> result =
      ReadPinned<StoredScene>(key, [&](Conn& conn, const Row& row) -> StatusOr<StoredScene> {
        sqlite3* db = conn.db();
        RELIGHT_ASSIGN_OR_RETURN(const std::vector<internal::StreamInfo> streams,
                                 ListHalf(db, row, Half::kScene));
        StoredScene out;
        out.info = row.info;
        RELIGHT_ASSIGN_OR_RETURN(out.streams,
                                 ReadStreamsToStrings(db, streams, options_.hooks, key));
        return out;
      });
  if (!result.ok() && result.status().code() == StatusCode::kDataLoss) {
    (void)Quarantine(key, Half::kScene, "", result.status());  // best effort
    return result.status().WithContext("scene " + key + " (dropped; upload it again)");
  }
  return result;
}

Status SqliteSceneStore::ReadStreamsInto(
    Conn& conn, const std::string& key, std::span<const internal::StreamInfo> streams,
    const std::function<StatusOr<void*>(const internal::StreamInfo&)>& allocate) {
  // Helpers for the large streams: idle pooled connections, each with a
  // snapshot taken now, just after this one's (ReadStream falls back to
  // `conn` for anything a newer snapshot shows differently).
  int64_t largest = 0;
  for (const internal::StreamInfo& s : streams) largest = std::max(largest, s.size_bytes);
  std::vector<std::unique_ptr<ReadLease>> helper_leases;
  std::vector<sqlite3*> helpers;
  if (largest >= internal::kParallelReadMinChunks * options_.chunk_bytes) {
    while (static_cast<int>(helpers.size()) + 1 < read_threads_) {
      StatusOr<Conn*> c = AcquireReader(/*wait=*/false);
      if (!c.ok() || *c == nullptr) break;  // fewer helpers, not an error
      auto lease = std::make_unique<ReadLease>(this, *c);
      if (!lease->BeginSnapshot().ok()) break;
      helpers.push_back(lease->conn().db());
      helper_leases.push_back(std::move(lease));
    }
  }
  for (const internal::StreamInfo& s : streams) {
    RELIGHT_ASSIGN_OR_RETURN(void* dest, allocate(s));
    if (dest == nullptr) return InternalError("the sink gave no memory for " + s.role);
    internal::ChunkObserver obs;
    if (options_.hooks != nullptr) {
      obs = [this, &key, &s](int64_t seq) { options_.hooks->AfterChunkRead(key, s.role, seq); };
    }
    RELIGHT_RETURN_IF_ERROR(internal::ReadStream(conn.db(), s, dest, obs, helpers));
  }
  return OkStatus();
}

Status SqliteSceneStore::GetFactor(std::string_view key_view, FactorSink& sink) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key_view));
  const std::string key(key_view);
  // ReadPinned wants a value; the streams land in the sink's memory.
  StatusOr<bool> result = ReadPinned<bool>(key, [&](Conn& conn, const Row& row) -> StatusOr<bool> {
    if (!row.info.has_factor) return NotFoundError("scene " + key + " has no stored factor");
    RELIGHT_ASSIGN_OR_RETURN(const std::vector<internal::StreamInfo> streams,
                             ListHalf(conn.db(), row, Half::kFactor));
    RELIGHT_RETURN_IF_ERROR(sink.Begin(row.info));
    RELIGHT_RETURN_IF_ERROR(ReadStreamsInto(conn, key, streams, [&](const internal::StreamInfo& s) {
      return sink.Allocate(s.role, static_cast<StreamKind>(s.kind),
                           static_cast<uint64_t>(s.size_bytes));
    }));
    return true;
  });
  if (result.ok()) return OkStatus();
  if (result.status().code() == StatusCode::kDataLoss) {
    (void)Quarantine(key, Half::kFactor, "", result.status());  // best effort
    return result.status().WithContext("factor of scene " + key + " (dropped; refactor it)");
  }
  return result.status();
}

Status SqliteSceneStore::GetResource(std::string_view key_view, std::string_view resource,
                                     ResourceSink& sink) {
  RELIGHT_RETURN_IF_ERROR(ValidateKeyAndResource(key_view, resource));
  const std::string key(key_view);
  StatusOr<bool> result = ReadPinned<bool>(key, [&](Conn& conn, const Row& row) -> StatusOr<bool> {
    const std::vector<ResourceInfo>& all = row.info.resources;
    const auto it = std::find_if(all.begin(), all.end(),
                                 [&](const ResourceInfo& r) { return r.name == resource; });
    if (it == all.end()) {
      return NotFoundError("scene " + key + " has no resource " + std::string(resource));
    }
    RELIGHT_ASSIGN_OR_RETURN(
        const std::vector<internal::StreamInfo> streams,
        ListHalf(conn.db(), row, Half::kResource, static_cast<std::size_t>(it - all.begin())));
    RELIGHT_RETURN_IF_ERROR(sink.Begin(row.info, it->summary));
    RELIGHT_RETURN_IF_ERROR(ReadStreamsInto(conn, key, streams, [&](const internal::StreamInfo& s) {
      return sink.Allocate(s.role, static_cast<uint64_t>(s.size_bytes));
    }));
    return true;
  });
  if (result.ok()) return OkStatus();
  if (result.status().code() == StatusCode::kDataLoss) {
    (void)Quarantine(key, Half::kResource, resource, result.status());  // best effort
    return result.status().WithContext("resource " + std::string(resource) + " of scene " + key +
                                       " (dropped; put it again)");
  }
  return result.status();
}

namespace {

// A ResourceSink that reads every stream into a string.
class StringSink final : public ResourceSink {
 public:
  explicit StringSink(StoredResource* out) : out_(out) {}
  Status Begin(const SceneInfo& info, const ResourceSummary& summary) override {
    out_->info = info;
    out_->summary = summary;
    return OkStatus();
  }
  StatusOr<void*> Allocate(std::string_view role, uint64_t size) override {
    std::string& bytes = out_->streams[std::string(role)];
    bytes.assign(static_cast<std::size_t>(size), '\0');
    return static_cast<void*>(bytes.data());  // never nullptr, even when empty
  }

 private:
  StoredResource* out_;
};

}  // namespace

StatusOr<StoredResource> SqliteSceneStore::GetResource(std::string_view key,
                                                       std::string_view resource) {
  StoredResource out;
  out.name = std::string(resource);
  StringSink sink(&out);
  RELIGHT_RETURN_IF_ERROR(GetResource(key, resource, sink));
  return out;
}

StatusOr<SceneInfo> SqliteSceneStore::Stat(std::string_view key) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key));
  RELIGHT_ASSIGN_OR_RETURN(Conn * conn, AcquireReader());
  ReadLease lease(this, conn);
  RELIGHT_RETURN_IF_ERROR(lease.Begin());  // the row and its resources from one snapshot
  RELIGHT_ASSIGN_OR_RETURN(const std::optional<Row> row, ReadRow(conn->db(), key));
  if (!row) return NotFoundError("scene " + std::string(key) + " is not stored");
  std::optional<SceneInfo> info = row->info;
  MutexLock l(&mu_);
  auto it = pending_touches_.find(key);
  if (it != pending_touches_.end()) info->last_used_unix_ms = it->second.unix_ms;
  return *info;
}

StatusOr<std::vector<SceneInfo>> SqliteSceneStore::List() {
  RELIGHT_ASSIGN_OR_RETURN(Conn * conn, AcquireReader());
  ReadLease lease(this, conn);
  RELIGHT_RETURN_IF_ERROR(lease.Begin());  // the rows and their resources from one snapshot
  std::vector<std::pair<int64_t, SceneInfo>> rows;
  {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s, Stmt::Prepare(conn->db(),
                              std::string("SELECT ") + kInfoColumns + " FROM scenes ORDER BY key"));
    for (;;) {
      RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("list scenes"));
      if (!row) break;
      rows.emplace_back(s.Int(11), InfoFromRow(s));
    }
  }
  {
    // Both in key order: one merge pass gives each row its resources.
    RELIGHT_ASSIGN_OR_RETURN(Stmt s,
                             Stmt::Prepare(conn->db(), std::string("SELECT ") + kResourceColumns +
                                                           " FROM resources ORDER BY "
                                                           "scene_key, name"));
    std::size_t at = 0;
    for (;;) {
      RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("list resources"));
      if (!row) break;
      const std::string owner = s.Text(0);
      while (at < rows.size() && rows[at].second.key < owner) ++at;
      if (at < rows.size() && rows[at].second.key == owner) {
        AddResource(&rows[at].second, ResourceFromRow(s));
      }
    }
  }
  {
    MutexLock l(&mu_);
    for (auto& [seq, info] : rows) {
      auto it = pending_touches_.find(info.key);
      if (it != pending_touches_.end()) {
        seq = it->second.seq;
        info.last_used_unix_ms = it->second.unix_ms;
      }
    }
  }
  std::sort(rows.begin(), rows.end(),
            [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<SceneInfo> out;
  out.reserve(rows.size());
  for (auto& r : rows) out.push_back(std::move(r.second));
  return out;
}

StatusOr<std::vector<ResourceInfo>> SqliteSceneStore::ListResources(std::string_view key) {
  RELIGHT_ASSIGN_OR_RETURN(SceneInfo info, Stat(key));
  return std::move(info.resources);
}

Status SqliteSceneStore::Delete(std::string_view key_view) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key_view));
  const std::string key(key_view);
  MutexLock w(&write_mu_);
  sqlite3* db = writer_->db();
  return InWriteTxn(db, options_.hooks, key, [&]() -> Status {
    write_mu_.AssertHeld();  // the caller's lock, held across InWriteTxn
    RELIGHT_RETURN_IF_ERROR(ApplyTouchesLocked());
    RELIGHT_RETURN_IF_ERROR(DeleteLocked(key, Half::kScene));
    if (sqlite3_changes(db) == 0) return NotFoundError("scene " + key + " is not stored");
    return OkStatus();
  });
}

StatusOr<int64_t> SqliteSceneStore::TotalBytes() {
  RELIGHT_ASSIGN_OR_RETURN(Conn * conn, AcquireReader());
  ReadLease lease(this, conn);
  return QueryInt(conn->db(),
                  std::string("SELECT coalesce(sum(") + kTotalBytes + "), 0) FROM scenes");
}

Status SqliteSceneStore::Flush() {
  MutexLock w(&write_mu_);
  if (writer_ == nullptr) return OkStatus();
  sqlite3* db = writer_->db();
  RELIGHT_RETURN_IF_ERROR(InWriteTxn(db, nullptr, "", [&] {
    write_mu_.AssertHeld();  // the caller's lock, held across InWriteTxn
    return ApplyTouchesLocked();
  }));
  const int rc =
      sqlite3_wal_checkpoint_v2(db, nullptr, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
  if (rc != SQLITE_OK && rc != SQLITE_BUSY) return SqlStatus(db, rc, "checkpoint");
  return OkStatus();
}

StatusOr<std::vector<SqliteSceneStore::QuarantineEntry>> SqliteSceneStore::QuarantineLog() {
  RELIGHT_ASSIGN_OR_RETURN(Conn * conn, AcquireReader());
  ReadLease lease(this, conn);
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt s, Stmt::Prepare(conn->db(), "SELECT key, unix_ms, reason FROM quarantine ORDER BY id"));
  std::vector<QuarantineEntry> out;
  for (;;) {
    RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("read quarantine log"));
    if (!row) break;
    out.push_back({s.Text(0), s.Int(1), s.Text(2)});
  }
  return out;
}

}  // namespace relight::storage
