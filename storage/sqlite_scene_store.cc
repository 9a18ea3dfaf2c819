#include "storage/sqlite_scene_store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <functional>
#include <new>
#include <optional>
#include <thread>

#include "storage/chunked_stream.h"
#include "storage/factor_format.h"
#include "storage/schema.h"
#include "storage/sqlite_db.h"
#include "storage/vfs_shim.h"

namespace relight::storage {

using internal::Exec;
using internal::QueryInt;
using internal::SqlStatus;
using internal::Stmt;

static_assert(SqliteSceneStore::kSchemaVersion == internal::kCurrentSchemaVersion);

std::string SceneInfo::ToString() const {
  return "scene " + key + " \"" + name + "\": " + std::to_string(total_bytes()) + " bytes" +
         (has_factor ? ", factored (" + std::to_string(num_patches) + " patches, " +
                           std::string(engine::ScalarName(scalar)) + ")"
                     : ", no factor");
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

constexpr const char* kInfoColumns =
    "key, name, created_unix_ms, last_used_unix_ms, scene_bytes, patch_bytes, factor_bytes, "
    "response_bytes, has_factor, num_patches, scalar, lru_seq";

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
  i.scalar =
      s.Int(10) == internal::kScalarFloat64 ? engine::Scalar::kDouble : engine::Scalar::kFloat;
  return i;
}

// Emitter responses stream: u32 count, then per response u32 name length,
// name bytes, u64 float count, floats (little-endian).
std::string EncodeResponses(std::span<const EmitterResponse> responses) {
  std::string out;
  auto put = [&out](const void* p, std::size_t n) {
    if (n > 0) out.append(static_cast<const char*>(p), n);  // p may be null when n == 0
  };
  const auto count = static_cast<uint32_t>(responses.size());
  put(&count, 4);
  for (const EmitterResponse& r : responses) {
    const auto len = static_cast<uint32_t>(r.name.size());
    const uint64_t floats = r.radiosity.size();
    put(&len, 4);
    put(r.name.data(), len);
    put(&floats, 8);
    put(r.radiosity.data(), floats * sizeof(float));
  }
  return out;
}

StatusOr<std::vector<EmitterResponse>> DecodeResponses(std::string_view in, int num_patches) {
  std::size_t pos = 0;
  auto get = [&](void* p, std::size_t n) {
    if (in.size() - pos < n) return false;
    if (n > 0) std::memcpy(p, in.data() + pos, n);
    pos += n;
    return true;
  };
  auto bad = [] { return DataLossError("emitter responses: malformed record"); };
  uint32_t count = 0;
  if (!get(&count, 4)) return bad();
  std::vector<EmitterResponse> out;
  for (uint32_t k = 0; k < count; ++k) {
    uint32_t len = 0;
    uint64_t floats = 0;
    EmitterResponse r;
    if (!get(&len, 4) || in.size() - pos < len) return bad();
    r.name.assign(in.data() + pos, len);
    pos += len;
    if (!get(&floats, 8) || floats != static_cast<uint64_t>(num_patches) * 3 ||
        (in.size() - pos) / sizeof(float) < floats) {
      return bad();
    }
    r.radiosity.resize(floats);
    (void)get(r.radiosity.data(), floats * sizeof(float));
    out.push_back(std::move(r));
  }
  if (pos != in.size()) return bad();
  return out;
}

template <typename T>
const std::vector<engine::ChannelSystem<T>>* SystemsOf(const engine::RadiositySystem& s) {
  if constexpr (std::is_same_v<T, float>) {
    return s.float_systems();
  } else {
    return s.double_systems();
  }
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
    std::lock_guard<std::mutex> l(mu_);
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
  RELIGHT_ASSIGN_OR_RETURN(store->writer_, Conn::Open(path, options, /*writer=*/true));
  RELIGHT_RETURN_IF_ERROR(internal::CreateOrMigrate(store->writer_->db(), options.chunk_bytes));
  RELIGHT_ASSIGN_OR_RETURN(
      const int64_t max_seq,
      QueryInt(store->writer_->db(), "SELECT coalesce(max(lru_seq), 0) FROM scenes"));
  store->next_seq_ = max_seq + 1;
  return store;
}

StatusOr<SqliteSceneStore::Conn*> SqliteSceneStore::AcquireReader(bool wait) {
  {
    std::unique_lock<std::mutex> l(mu_);
    auto free = [&] { return !idle_readers_.empty() || open_readers_ < options_.max_readers; };
    if (!wait && !free()) return nullptr;
    reader_free_.wait(l, free);
    if (!idle_readers_.empty()) {
      Conn* c = idle_readers_.back().release();
      idle_readers_.pop_back();
      return c;
    }
    ++open_readers_;
  }
  StatusOr<std::unique_ptr<Conn>> c = Conn::Open(path_, options_, /*writer=*/false);
  if (!c.ok()) {
    std::lock_guard<std::mutex> l(mu_);
    --open_readers_;
    reader_free_.notify_one();
    return c.status();
  }
  return c->release();
}

void SqliteSceneStore::ReleaseReader(Conn* conn) {
  std::lock_guard<std::mutex> l(mu_);
  idle_readers_.emplace_back(conn);
  reader_free_.notify_one();
}

void SqliteSceneStore::Pin(const std::string& key) {
  std::lock_guard<std::mutex> l(mu_);
  ++pins_[key];
}

void SqliteSceneStore::Unpin(const std::string& key) {
  std::lock_guard<std::mutex> l(mu_);
  auto it = pins_.find(key);
  if (it != pins_.end() && --it->second == 0) pins_.erase(it);
}

void SqliteSceneStore::RecordTouch(const std::string& key) {
  std::lock_guard<std::mutex> l(mu_);
  pending_touches_[key] = Touch{NowUnixMs(), next_seq_++};
}

Status SqliteSceneStore::ApplyTouchesLocked() {
  std::map<std::string, Touch, std::less<>> touches;
  {
    std::lock_guard<std::mutex> l(mu_);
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
    std::lock_guard<std::mutex> l(mu_);
    for (auto& [k, t] : touches) pending_touches_.emplace(k, t);
  }
  return st;
}

Status SqliteSceneStore::DeleteLocked(const std::string& key, bool factor_only) {
  sqlite3* db = writer_->db();
  if (factor_only) {
    RELIGHT_RETURN_IF_ERROR(internal::DeleteStreams(db, key, "factor/"));
    RELIGHT_RETURN_IF_ERROR(internal::DeleteStreams(db, key, internal::kResponsesRole));
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s, Stmt::Prepare(db,
                              "UPDATE scenes SET has_factor = 0, factor_bytes = 0, "
                              "response_bytes = 0, num_patches = 0, scalar = 0 WHERE key = ?"));
    s.Bind(1, key);
    return s.Run("drop factor");
  }
  RELIGHT_RETURN_IF_ERROR(internal::DeleteStreams(db, key, ""));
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
        Stmt s, Stmt::Prepare(writer_->db(),
                              "SELECT key, scene_bytes + patch_bytes + factor_bytes + "
                              "response_bytes FROM scenes WHERE key != ? ORDER BY lru_seq"));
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
      std::lock_guard<std::mutex> l(mu_);
      if (pins_.count(key) != 0) continue;  // being read: not evicted under its reader
    }
    RELIGHT_RETURN_IF_ERROR(DeleteLocked(key, /*factor_only=*/false));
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

Status SqliteSceneStore::PutScene(const SceneRecord& record) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(record.key));
  std::lock_guard<std::mutex> w(write_mu_);
  sqlite3* db = writer_->db();
  int64_t seq;
  {
    std::lock_guard<std::mutex> l(mu_);
    seq = next_seq_++;
  }
  const int64_t now = NowUnixMs();
  return InWriteTxn(db, options_.hooks, record.key, [&]() -> Status {
    RELIGHT_RETURN_IF_ERROR(ApplyTouchesLocked());
    {
      RELIGHT_ASSIGN_OR_RETURN(
          Stmt up, Stmt::Prepare(db,
                                 "UPDATE scenes SET name = ?, last_used_unix_ms = ?, lru_seq = ? "
                                 "WHERE key = ?"));
      up.Bind(1, record.name).Bind(2, now).Bind(3, seq).Bind(4, record.key);
      RELIGHT_RETURN_IF_ERROR(up.Run("update scene"));
      if (sqlite3_changes(db) > 0) return OkStatus();
    }
    const auto scene_bytes = static_cast<int64_t>(record.scene_blob.size());
    const auto patch_bytes = static_cast<int64_t>(record.patch_blob.size());
    RELIGHT_RETURN_IF_ERROR(EvictForLocked(record.key, scene_bytes + patch_bytes));
    {
      RELIGHT_ASSIGN_OR_RETURN(
          Stmt ins, Stmt::Prepare(db,
                                  "INSERT INTO scenes(key, name, created_unix_ms, "
                                  "last_used_unix_ms, lru_seq, scene_bytes, patch_bytes) "
                                  "VALUES(?, ?, ?, ?, ?, ?, ?)"));
      ins.Bind(1, record.key).Bind(2, record.name).Bind(3, now).Bind(4, now).Bind(5, seq);
      ins.Bind(6, scene_bytes).Bind(7, patch_bytes);
      RELIGHT_RETURN_IF_ERROR(ins.Run("insert scene"));
    }
    auto observer = [&](std::string_view role) -> internal::ChunkObserver {
      if (options_.hooks == nullptr) return {};
      return [this, &record, role](int64_t s) {
        options_.hooks->AfterChunkWritten(record.key, role, s);
      };
    };
    RELIGHT_RETURN_IF_ERROR(internal::WriteStream(db, record.key, internal::kSceneRole,
                                                  record.scene_blob.data(),
                                                  record.scene_blob.size(), options_.chunk_bytes,
                                                  observer(internal::kSceneRole))
                                .status());
    return internal::WriteStream(db, record.key, internal::kPatchesRole, record.patch_blob.data(),
                                 record.patch_blob.size(), options_.chunk_bytes,
                                 observer(internal::kPatchesRole))
        .status();
  });
}

Status SqliteSceneStore::PutFactor(std::string_view key_view, const engine::RadiositySystem& system,
                                   std::span<const EmitterResponse> responses) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key_view));
  const std::string key(key_view);
  const int n = system.num_patches();
  for (const EmitterResponse& r : responses) {
    if (r.radiosity.size() != static_cast<std::size_t>(n) * 3) {
      return InvalidArgumentError("emitter response " + r.name + " has " +
                                  std::to_string(r.radiosity.size()) + " values, expected " +
                                  std::to_string(static_cast<std::size_t>(n) * 3));
    }
  }
  const std::string response_record =
      responses.empty() ? std::string() : EncodeResponses(responses);
  const engine::AssemblyReport& report = system.report();
  const bool is_float = system.scalar() == engine::Scalar::kFloat;
  const std::size_t scalar_bytes = is_float ? sizeof(float) : sizeof(double);

  // The large arrays, without copying them: (role, pointer, bytes) per stream.
  struct Big {
    std::string role;
    const void* data;
    std::size_t bytes;
  };
  std::vector<Big> big;
  internal::FactorMeta meta;
  meta.scalar = is_float ? internal::kScalarFloat32 : internal::kScalarFloat64;
  meta.num_patches = n;
  meta.report = report;
  auto collect = [&](const auto* systems) {
    for (std::size_t k = 0; k < systems->size(); ++k) {
      const auto& cs = (*systems)[k];
      internal::FactorMetaEntry e;
      e.n = static_cast<int32_t>(cs.active.size());
      e.num_passive = static_cast<int32_t>(cs.passive.size());
      e.layout = internal::kLayoutRfpTransrNUploL;
      for (int c = 0; c < engine::kNumChannels; ++c) {
        if (report.channel_factor[static_cast<std::size_t>(c)] == static_cast<int>(k)) {
          e.channel_mask |= 1u << c;
        }
      }
      e.active = cs.active;
      e.passive = cs.passive;
      e.sqrt_d_bytes.assign(reinterpret_cast<const char*>(cs.sqrt_d.data()),
                            cs.sqrt_d.size() * scalar_bytes);
      e.rfp_bytes = cs.factor.data().size_bytes();
      e.coupling_bytes = cs.passive_coupling.size_bytes();
      meta.factors.push_back(std::move(e));
      big.push_back({internal::RfpRole(static_cast<int>(k)), cs.factor.data().data(),
                     cs.factor.data().size_bytes()});
      big.push_back({internal::CouplingRole(static_cast<int>(k)), cs.passive_coupling.data(),
                     cs.passive_coupling.size_bytes()});
    }
  };
  if (is_float) {
    collect(system.float_systems());
  } else {
    collect(system.double_systems());
  }
  int64_t factor_bytes = 0;
  for (const Big& b : big) factor_bytes += static_cast<int64_t>(b.bytes);
  // The metadata record's size does not depend on the checksums it will
  // carry, so encoding it now (with zero checksums) gives its exact size.
  factor_bytes += static_cast<int64_t>(internal::EncodeFactorMeta(meta).size());

  std::lock_guard<std::mutex> w(write_mu_);
  sqlite3* db = writer_->db();
  int64_t seq;
  {
    std::lock_guard<std::mutex> l(mu_);
    seq = next_seq_++;
  }
  const int64_t now = NowUnixMs();
  return InWriteTxn(db, options_.hooks, key, [&]() -> Status {
    RELIGHT_RETURN_IF_ERROR(ApplyTouchesLocked());
    int64_t scene_part = 0;
    {
      RELIGHT_ASSIGN_OR_RETURN(
          Stmt s, Stmt::Prepare(db, "SELECT scene_bytes + patch_bytes FROM scenes WHERE key = ?"));
      s.Bind(1, key);
      RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("find scene"));
      if (!row) return NotFoundError("scene " + key + " is not stored; PutScene first");
      scene_part = s.Int(0);
    }
    RELIGHT_RETURN_IF_ERROR(DeleteLocked(key, /*factor_only=*/true));
    const auto response_bytes = static_cast<int64_t>(response_record.size());
    RELIGHT_RETURN_IF_ERROR(EvictForLocked(key, scene_part + factor_bytes + response_bytes));
    for (std::size_t i = 0; i < big.size(); ++i) {
      const std::string& role = big[i].role;
      internal::ChunkObserver obs;
      if (options_.hooks != nullptr) {
        obs = [this, &key, &role](int64_t s) { options_.hooks->AfterChunkWritten(key, role, s); };
      }
      RELIGHT_ASSIGN_OR_RETURN(const uint64_t sum,
                               internal::WriteStream(db, key, role, big[i].data, big[i].bytes,
                                                     options_.chunk_bytes, obs));
      internal::FactorMetaEntry& e = meta.factors[i / 2];
      (i % 2 == 0 ? e.rfp_xxh3 : e.coupling_xxh3) = sum;
    }
    const std::string meta_record = internal::EncodeFactorMeta(meta);
    RELIGHT_RETURN_IF_ERROR(internal::WriteStream(db, key, internal::kMetaRole, meta_record.data(),
                                                  meta_record.size(), options_.chunk_bytes, {})
                                .status());
    if (!responses.empty()) {
      RELIGHT_RETURN_IF_ERROR(internal::WriteStream(db, key, internal::kResponsesRole,
                                                    response_record.data(), response_record.size(),
                                                    options_.chunk_bytes, {})
                                  .status());
    }
    RELIGHT_ASSIGN_OR_RETURN(Stmt up,
                             Stmt::Prepare(db,
                                           "UPDATE scenes SET has_factor = 1, factor_bytes = ?, "
                                           "response_bytes = ?, num_patches = ?, scalar = ?, "
                                           "last_used_unix_ms = ?, lru_seq = ? WHERE key = ?"));
    up.Bind(1, factor_bytes).Bind(2, response_bytes).Bind(3, int64_t{n});
    up.Bind(4, int64_t{meta.scalar}).Bind(5, now).Bind(6, seq).Bind(7, key);
    return up.Run("mark factored");
  });
}

void SqliteSceneStore::Quarantine(const std::string& key, bool factor_only, const Status& why) {
  std::lock_guard<std::mutex> w(write_mu_);
  sqlite3* db = writer_->db();
  // Best effort: if even this fails (a damaged file), the read still reported
  // DATA_LOSS and returned nothing; the next read will find the damage again.
  (void)InWriteTxn(db, nullptr, key, [&]() -> Status {
    RELIGHT_RETURN_IF_ERROR(DeleteLocked(key, factor_only));
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s, Stmt::Prepare(db, "INSERT INTO quarantine(key, unix_ms, reason) VALUES(?, ?, ?)"));
    s.Bind(1, key).Bind(2, NowUnixMs());
    s.Bind(3, std::string(factor_only ? "factor dropped: " : "record dropped: ") + why.ToString());
    return s.Run("log quarantine");
  });
}

namespace {

StatusOr<std::optional<SceneInfo>> ReadInfo(sqlite3* db, std::string_view key) {
  RELIGHT_ASSIGN_OR_RETURN(Stmt s, Stmt::Prepare(db, std::string("SELECT ") + kInfoColumns +
                                                         " FROM scenes WHERE key = ?"));
  s.Bind(1, key);
  RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("read scene row"));
  if (!row) return std::optional<SceneInfo>();
  return std::optional<SceneInfo>(InfoFromRow(s));
}

}  // namespace

template <typename R, typename Fn>
StatusOr<R> SqliteSceneStore::ReadPinned(const std::string& key, Fn&& read) {
  Pin(key);
  StatusOr<R> result = [&]() -> StatusOr<R> {
    RELIGHT_ASSIGN_OR_RETURN(Conn * conn, AcquireReader());
    ReadLease lease(this, conn);
    RELIGHT_RETURN_IF_ERROR(lease.Begin());
    RELIGHT_ASSIGN_OR_RETURN(const std::optional<SceneInfo> info, ReadInfo(conn->db(), key));
    if (!info) return NotFoundError("scene " + key + " is not stored");
    return read(*conn, *info);
  }();
  Unpin(key);
  if (result.ok()) RecordTouch(key);
  return result;
}

StatusOr<StoredScene> SqliteSceneStore::GetScene(std::string_view key_view) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key_view));
  const std::string key(key_view);
  StatusOr<StoredScene> result =
      ReadPinned<StoredScene>(key, [&](Conn& conn, const SceneInfo& info) -> StatusOr<StoredScene> {
        sqlite3* db = conn.db();
        auto observer = [&](std::string_view role) -> internal::ChunkObserver {
          if (options_.hooks == nullptr) return {};
          return [this, &key, role](int64_t s) { options_.hooks->AfterChunkRead(key, role, s); };
        };
        StoredScene out;
        out.info = info;
        RELIGHT_ASSIGN_OR_RETURN(out.scene_blob,
                                 internal::ReadStreamToString(db, key, internal::kSceneRole,
                                                              observer(internal::kSceneRole)));
        RELIGHT_ASSIGN_OR_RETURN(out.patch_blob,
                                 internal::ReadStreamToString(db, key, internal::kPatchesRole,
                                                              observer(internal::kPatchesRole)));
        if (static_cast<int64_t>(out.scene_blob.size()) != info.scene_bytes ||
            static_cast<int64_t>(out.patch_blob.size()) != info.patch_bytes) {
          return DataLossError("scene " + key + ": blob sizes disagree with the scene row");
        }
        return out;
      });
  if (!result.ok() && result.status().code() == StatusCode::kDataLoss) {
    Quarantine(key, /*factor_only=*/false, result.status());
    return result.status().WithContext("scene " + key + " (dropped; upload it again)");
  }
  return result;
}

template <typename T>
StatusOr<StoredFactor> SqliteSceneStore::ReadFactor(Conn& conn, const std::string& key,
                                                    const std::string& meta_bytes,
                                                    int num_patches) {
  sqlite3* db = conn.db();
  RELIGHT_ASSIGN_OR_RETURN(internal::FactorMeta meta, internal::DecodeFactorMeta(meta_bytes));
  const uint32_t want_scalar =
      std::is_same_v<T, float> ? internal::kScalarFloat32 : internal::kScalarFloat64;
  if (meta.scalar != want_scalar || meta.num_patches != num_patches) {
    return DataLossError("factor metadata disagrees with the scene row (scalar or patch count)");
  }
  // Helpers for the large arrays: idle pooled connections, each with a
  // snapshot taken now, just after this one's (ReadStream falls back to `db`
  // for anything a newer snapshot shows differently).
  uint64_t largest = 0;
  for (const internal::FactorMetaEntry& e : meta.factors) {
    largest = std::max({largest, e.rfp_bytes, e.coupling_bytes});
  }
  std::vector<std::unique_ptr<ReadLease>> helper_leases;
  std::vector<sqlite3*> helpers;
  if (largest >= static_cast<uint64_t>(internal::kParallelReadMinChunks * options_.chunk_bytes)) {
    while (static_cast<int>(helpers.size()) + 1 < read_threads_) {
      StatusOr<Conn*> c = AcquireReader(/*wait=*/false);
      if (!c.ok() || *c == nullptr) break;  // fewer helpers, not an error
      auto lease = std::make_unique<ReadLease>(this, *c);
      if (!lease->BeginSnapshot().ok()) break;
      helpers.push_back(lease->conn().db());
      helper_leases.push_back(std::move(lease));
    }
  }
  // Reads stream `role` straight into `dest`, after checking it is the
  // stream the metadata names (size and stream checksum).
  auto read_into = [&](const std::string& role, void* dest, uint64_t bytes,
                       uint64_t xxh3) -> Status {
    RELIGHT_ASSIGN_OR_RETURN(const std::optional<internal::StreamInfo> info,
                             internal::FindStream(db, key, role));
    if (!info) return DataLossError("stream " + role + " is missing");
    if (static_cast<uint64_t>(info->size_bytes) != bytes || info->xxh3 != xxh3) {
      return DataLossError("stream " + role + " does not match the factor metadata");
    }
    internal::ChunkObserver obs;
    if (options_.hooks != nullptr) {
      obs = [this, &key, &role](int64_t s) { options_.hooks->AfterChunkRead(key, role, s); };
    }
    return internal::ReadStream(db, *info, dest, obs, helpers);
  };
  std::vector<engine::ChannelSystem<T>> systems;
  try {
    for (std::size_t k = 0; k < meta.factors.size(); ++k) {
      internal::FactorMetaEntry& e = meta.factors[k];
      engine::ChannelSystem<T> cs;
      cs.active = std::move(e.active);
      cs.passive = std::move(e.passive);
      cs.sqrt_d.resize(static_cast<std::size_t>(e.n));
      if (e.n > 0) std::memcpy(cs.sqrt_d.data(), e.sqrt_d_bytes.data(), e.sqrt_d_bytes.size());
      const std::size_t packed = engine::RfpCholesky<T>::PackedSize(e.n);
      if (e.rfp_bytes != packed * sizeof(T) ||
          e.coupling_bytes !=
              static_cast<uint64_t>(e.n) * static_cast<uint64_t>(e.num_passive) * sizeof(T)) {
        return DataLossError("factor " + std::to_string(k) +
                             ": array sizes do not match its order");
      }
      engine::HugeBuffer<T> rfp(packed);
      RELIGHT_RETURN_IF_ERROR(
          read_into(internal::RfpRole(static_cast<int>(k)), rfp.data(), e.rfp_bytes, e.rfp_xxh3));
      cs.passive_coupling = engine::HugeBuffer<T>(e.coupling_bytes / sizeof(T));
      RELIGHT_RETURN_IF_ERROR(read_into(internal::CouplingRole(static_cast<int>(k)),
                                        cs.passive_coupling.data(), e.coupling_bytes,
                                        e.coupling_xxh3));
      StatusOr<engine::RfpCholesky<T>> f =
          engine::RfpCholesky<T>::FromRfpArray(e.n, /*factored=*/true, std::move(rfp));
      if (!f.ok()) return DataLossError(f.status().message());
      cs.factor = std::move(f).value();
      systems.push_back(std::move(cs));
    }
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("out of memory reading the factor of scene " + key);
  }
  RELIGHT_ASSIGN_OR_RETURN(std::optional<internal::StreamInfo> resp,
                           internal::FindStream(db, key, internal::kResponsesRole));
  std::vector<EmitterResponse> responses;
  if (resp) {
    std::string bytes(static_cast<std::size_t>(std::max<int64_t>(resp->size_bytes, 0)), '\0');
    RELIGHT_RETURN_IF_ERROR(internal::ReadStream(db, *resp, bytes.data(), {}));
    RELIGHT_ASSIGN_OR_RETURN(responses, DecodeResponses(bytes, num_patches));
  }
  RELIGHT_ASSIGN_OR_RETURN(engine::RadiositySystem system,
                           engine::RadiositySystem::FromParts<T>(
                               num_patches, std::move(meta.report), std::move(systems)));
  return StoredFactor{std::move(system), std::move(responses)};
}

StatusOr<StoredFactor> SqliteSceneStore::GetFactor(std::string_view key_view) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key_view));
  const std::string key(key_view);
  StatusOr<StoredFactor> result = ReadPinned<StoredFactor>(
      key, [&](Conn& conn, const SceneInfo& info) -> StatusOr<StoredFactor> {
        if (!info.has_factor) return NotFoundError("scene " + key + " has no stored factor");
        RELIGHT_ASSIGN_OR_RETURN(
            const std::string meta,
            internal::ReadStreamToString(conn.db(), key, internal::kMetaRole, {}));
        return info.scalar == engine::Scalar::kFloat
                   ? ReadFactor<float>(conn, key, meta, info.num_patches)
                   : ReadFactor<double>(conn, key, meta, info.num_patches);
      });
  if (result.ok()) return result;
  const StatusCode code = result.status().code();
  if (code == StatusCode::kDataLoss) {
    Quarantine(key, /*factor_only=*/true, result.status());
    return result.status().WithContext("factor of scene " + key + " (dropped; refactor it)");
  }
  if (code == StatusCode::kUnimplemented) {  // another format version: a cache miss
    Quarantine(key, /*factor_only=*/true, result.status());
    return NotFoundError("factor of scene " + key + " is in an unsupported format (" +
                         result.status().message() + "); dropped, refactor it");
  }
  return result;
}

StatusOr<SceneInfo> SqliteSceneStore::Stat(std::string_view key) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key));
  RELIGHT_ASSIGN_OR_RETURN(Conn * conn, AcquireReader());
  ReadLease lease(this, conn);
  RELIGHT_ASSIGN_OR_RETURN(std::optional<SceneInfo> info, ReadInfo(conn->db(), key));
  if (!info) return NotFoundError("scene " + std::string(key) + " is not stored");
  std::lock_guard<std::mutex> l(mu_);
  auto it = pending_touches_.find(key);
  if (it != pending_touches_.end()) info->last_used_unix_ms = it->second.unix_ms;
  return *info;
}

StatusOr<std::vector<SceneInfo>> SqliteSceneStore::List() {
  RELIGHT_ASSIGN_OR_RETURN(Conn * conn, AcquireReader());
  ReadLease lease(this, conn);
  std::vector<std::pair<int64_t, SceneInfo>> rows;
  {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s, Stmt::Prepare(conn->db(), std::string("SELECT ") + kInfoColumns + " FROM scenes"));
    for (;;) {
      RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("list scenes"));
      if (!row) break;
      rows.emplace_back(s.Int(11), InfoFromRow(s));
    }
  }
  {
    std::lock_guard<std::mutex> l(mu_);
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

Status SqliteSceneStore::Delete(std::string_view key_view) {
  RELIGHT_RETURN_IF_ERROR(ValidateKey(key_view));
  const std::string key(key_view);
  std::lock_guard<std::mutex> w(write_mu_);
  sqlite3* db = writer_->db();
  return InWriteTxn(db, options_.hooks, key, [&]() -> Status {
    RELIGHT_RETURN_IF_ERROR(ApplyTouchesLocked());
    RELIGHT_RETURN_IF_ERROR(DeleteLocked(key, /*factor_only=*/false));
    if (sqlite3_changes(db) == 0) return NotFoundError("scene " + key + " is not stored");
    return OkStatus();
  });
}

StatusOr<int64_t> SqliteSceneStore::TotalBytes() {
  RELIGHT_ASSIGN_OR_RETURN(Conn * conn, AcquireReader());
  ReadLease lease(this, conn);
  return QueryInt(conn->db(),
                  "SELECT coalesce(sum(scene_bytes + patch_bytes + factor_bytes + "
                  "response_bytes), 0) FROM scenes");
}

Status SqliteSceneStore::Flush() {
  std::lock_guard<std::mutex> w(write_mu_);
  if (writer_ == nullptr) return OkStatus();
  sqlite3* db = writer_->db();
  RELIGHT_RETURN_IF_ERROR(InWriteTxn(db, nullptr, "", [&] { return ApplyTouchesLocked(); }));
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
