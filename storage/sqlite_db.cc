#include "storage/sqlite_db.h"

#include <string>

namespace relight::storage::internal {

Status SqlStatus(sqlite3* db, int rc, std::string_view what) {
  std::string msg(what);
  msg += ": ";
  msg += db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  msg += " (sqlite code " + std::to_string(db != nullptr ? sqlite3_extended_errcode(db) : rc) + ")";
  switch (rc & 0xff) {
    case SQLITE_FULL:
    case SQLITE_NOMEM:
      return ResourceExhaustedError(std::move(msg));
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_IOERR:
    case SQLITE_CANTOPEN:
      return UnavailableError(std::move(msg));
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return DataLossError(std::move(msg));
    case SQLITE_READONLY:
    case SQLITE_PERM:
      return FailedPreconditionError(std::move(msg));
    default:
      return InternalError(std::move(msg));
  }
}

StatusOr<Stmt> Stmt::Prepare(sqlite3* db, std::string_view sql) {
  Stmt s;
  s.db_ = db;
  const int rc =
      sqlite3_prepare_v2(db, sql.data(), static_cast<int>(sql.size()), &s.stmt_, nullptr);
  if (rc != SQLITE_OK) return SqlStatus(db, rc, "prepare \"" + std::string(sql) + "\"");
  return s;
}

Stmt& Stmt::Bind(int i, int64_t v) {
  sqlite3_bind_int64(stmt_, i, v);
  return *this;
}
Stmt& Stmt::Bind(int i, double v) {
  sqlite3_bind_double(stmt_, i, v);
  return *this;
}
Stmt& Stmt::Bind(int i, std::string_view text) {
  sqlite3_bind_text64(stmt_, i, text.data(), text.size(), SQLITE_TRANSIENT, SQLITE_UTF8);
  return *this;
}
Stmt& Stmt::BindBlobStatic(int i, const void* data, std::size_t bytes) {
  // A zero-length blob needs a non-null pointer, or SQLite binds NULL.
  static const char kEmpty = 0;
  sqlite3_bind_blob64(stmt_, i, bytes == 0 ? &kEmpty : data, bytes, SQLITE_STATIC);
  return *this;
}
Stmt& Stmt::BindNull(int i) {
  sqlite3_bind_null(stmt_, i);
  return *this;
}

StatusOr<bool> Stmt::Step(std::string_view what) {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return SqlStatus(db_, rc, what);
}

Status Stmt::Run(std::string_view what) {
  for (;;) {
    RELIGHT_ASSIGN_OR_RETURN(const bool row, Step(what));
    if (!row) return OkStatus();
  }
}

std::string Stmt::Text(int col) const {
  const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, col));
  return p == nullptr ? std::string()
                      : std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, col)));
}

Status Exec(sqlite3* db, std::string_view sql) {
  const std::string s(sql);
  const int rc = sqlite3_exec(db, s.c_str(), nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) return SqlStatus(db, rc, s);
  return OkStatus();
}

StatusOr<int64_t> QueryInt(sqlite3* db, std::string_view sql) {
  RELIGHT_ASSIGN_OR_RETURN(Stmt s, Stmt::Prepare(db, sql));
  RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step(sql));
  if (!row) return InternalError("no result from " + std::string(sql));
  return s.Int(0);
}

}  // namespace relight::storage::internal
