// Internal to storage/: small RAII wrappers over the SQLite C API and the one
// place SQLite result codes become relight::Status.
//
// Not thread-safe: a Db (and its statements) is used by one thread at a time;
// the store hands connections out under its own locks.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>

#include "server/common/status.h"

namespace relight::storage::internal {

// Maps a SQLite result code to a Status with `what` and SQLite's message:
//   SQLITE_FULL, SQLITE_NOMEM        -> RESOURCE_EXHAUSTED
//   SQLITE_BUSY, SQLITE_LOCKED       -> UNAVAILABLE
//   SQLITE_CORRUPT, SQLITE_NOTADB    -> DATA_LOSS
//   SQLITE_IOERR, SQLITE_CANTOPEN    -> UNAVAILABLE
//   SQLITE_READONLY, SQLITE_PERM     -> FAILED_PRECONDITION
//   anything else                    -> INTERNAL
// REQUIRES: rc is an error code (not SQLITE_OK/ROW/DONE).
Status SqlStatus(sqlite3* db, int rc, std::string_view what);

// A prepared statement; finalized on destruction. Move-only.
class Stmt {
 public:
  Stmt() = default;
  ~Stmt() {
    if (stmt_ != nullptr) sqlite3_finalize(stmt_);
  }
  Stmt(Stmt&& o) noexcept : db_(o.db_), stmt_(std::exchange(o.stmt_, nullptr)) {}
  Stmt& operator=(Stmt&& o) noexcept {
    if (this != &o) {
      if (stmt_ != nullptr) sqlite3_finalize(stmt_);
      db_ = o.db_;
      stmt_ = std::exchange(o.stmt_, nullptr);
    }
    return *this;
  }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;

  static StatusOr<Stmt> Prepare(sqlite3* db, std::string_view sql);

  // Binds are 1-based, like SQLite's. Text and blobs are copied by SQLite
  // (SQLITE_TRANSIENT) unless the *Static variant is used, which requires the
  // memory to stay valid until the next Step/Reset.
  Stmt& Bind(int i, int64_t v);
  Stmt& Bind(int i, double v);
  Stmt& Bind(int i, std::string_view text);
  Stmt& BindBlobStatic(int i, const void* data, std::size_t bytes);
  Stmt& BindNull(int i);

  // Steps once: true with a row, false when done; an error Status otherwise.
  StatusOr<bool> Step(std::string_view what);
  // Steps to completion, expecting no row.
  Status Run(std::string_view what);
  void Reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }

  int64_t Int(int col) const { return sqlite3_column_int64(stmt_, col); }
  double Real(int col) const { return sqlite3_column_double(stmt_, col); }
  std::string Text(int col) const;
  bool IsNull(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  sqlite3_stmt* get() { return stmt_; }

 private:
  sqlite3* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
};

// Executes one or more statements without results.
Status Exec(sqlite3* db, std::string_view sql);
// A single integer result (e.g. "PRAGMA user_version").
StatusOr<int64_t> QueryInt(sqlite3* db, std::string_view sql);

}  // namespace relight::storage::internal
