#include "storage/vfs_shim.h"

#include <errno.h>
#include <sqlite3.h>

#include <map>
#include <memory>

#include "server/common/mutex.h"

namespace relight::storage::internal {
namespace {

struct Shim {
  sqlite3_vfs vfs;
  sqlite3_vfs* base;
  std::string name;
};

struct ShimFile {
  sqlite3_file file;  // must be first: SQLite sees this
  sqlite3_file* real() { return reinterpret_cast<sqlite3_file*>(this + 1); }
};

ShimFile* S(sqlite3_file* f) { return reinterpret_cast<ShimFile*>(f); }
const sqlite3_io_methods* M(sqlite3_file* f) { return S(f)->real()->pMethods; }

int Close(sqlite3_file* f) { return M(f)->xClose(S(f)->real()); }
int Read(sqlite3_file* f, void* p, int n, sqlite3_int64 off) {
  return M(f)->xRead(S(f)->real(), p, n, off);
}
int Write(sqlite3_file* f, const void* p, int n, sqlite3_int64 off) {
  const int rc = M(f)->xWrite(S(f)->real(), p, n, off);
  // The unix VFS reports only ENOSPC as SQLITE_FULL; a quota (EDQUOT) or a
  // file size limit (EFBIG) comes back as SQLITE_IOERR_WRITE. Both mean no
  // room, not a failing disk, so report them the same way (the store maps
  // SQLITE_FULL to RESOURCE_EXHAUSTED). errno is still the failed pwrite's:
  // the VFS makes no system call after it.
  if (rc == SQLITE_IOERR_WRITE && (errno == EDQUOT || errno == EFBIG)) return SQLITE_FULL;
  return rc;
}
int Truncate(sqlite3_file* f, sqlite3_int64 size) { return M(f)->xTruncate(S(f)->real(), size); }
int Sync(sqlite3_file* f, int flags) { return M(f)->xSync(S(f)->real(), flags); }
int FileSize(sqlite3_file* f, sqlite3_int64* size) { return M(f)->xFileSize(S(f)->real(), size); }
int Lock(sqlite3_file* f, int l) { return M(f)->xLock(S(f)->real(), l); }
int Unlock(sqlite3_file* f, int l) { return M(f)->xUnlock(S(f)->real(), l); }
int CheckReserved(sqlite3_file* f, int* out) { return M(f)->xCheckReservedLock(S(f)->real(), out); }
int FileControl(sqlite3_file* f, int op, void* arg) {
  return M(f)->xFileControl(S(f)->real(), op, arg);
}
int SectorSize(sqlite3_file* f) { return M(f)->xSectorSize(S(f)->real()); }
int DeviceCharacteristics(sqlite3_file* f) { return M(f)->xDeviceCharacteristics(S(f)->real()); }
int ShmMap(sqlite3_file* f, int pg, int sz, int extend, void volatile** p) {
  return M(f)->xShmMap(S(f)->real(), pg, sz, extend, p);
}
int ShmLock(sqlite3_file* f, int offset, int n, int flags) {
  return M(f)->xShmLock(S(f)->real(), offset, n, flags);
}
void ShmBarrier(sqlite3_file* f) { M(f)->xShmBarrier(S(f)->real()); }
int ShmUnmap(sqlite3_file* f, int del) { return M(f)->xShmUnmap(S(f)->real(), del); }
int Fetch(sqlite3_file* f, sqlite3_int64 off, int n, void** p) {
  return M(f)->xFetch(S(f)->real(), off, n, p);
}
int Unfetch(sqlite3_file* f, sqlite3_int64 off, void* p) {
  return M(f)->xUnfetch(S(f)->real(), off, p);
}

// One method table per io_methods version the base VFS hands out, so
// SQLite never calls a method the real file lacks.
const sqlite3_io_methods kMethods[4] = {
    {},
    {1, Close, Read, Write, Truncate, Sync, FileSize, Lock, Unlock, CheckReserved, FileControl,
     SectorSize, DeviceCharacteristics, nullptr, nullptr, nullptr, nullptr, nullptr, nullptr},
    {2, Close, Read, Write, Truncate, Sync, FileSize, Lock, Unlock, CheckReserved, FileControl,
     SectorSize, DeviceCharacteristics, ShmMap, ShmLock, ShmBarrier, ShmUnmap, nullptr, nullptr},
    {3, Close, Read, Write, Truncate, Sync, FileSize, Lock, Unlock, CheckReserved, FileControl,
     SectorSize, DeviceCharacteristics, ShmMap, ShmLock, ShmBarrier, ShmUnmap, Fetch, Unfetch},
};

int Open(sqlite3_vfs* vfs, sqlite3_filename name, sqlite3_file* f, int flags, int* out_flags) {
  const Shim* shim = static_cast<const Shim*>(vfs->pAppData);
  ShimFile* s = S(f);
  const int rc = shim->base->xOpen(shim->base, name, s->real(), flags, out_flags);
  const sqlite3_io_methods* m = s->real()->pMethods;
  if (m == nullptr) {
    f->pMethods = nullptr;
    return rc;
  }
  f->pMethods = &kMethods[m->iVersion < 1 ? 1 : m->iVersion > 3 ? 3 : m->iVersion];
  return rc;
}

}  // namespace

StatusOr<std::string> ShimVfs(const std::string& base_name) {
  static Mutex mu;
  // Never freed: SQLite keeps them.
  static std::map<std::string, std::unique_ptr<Shim>> shims GUARDED_BY(mu);
  MutexLock l(&mu);
  auto it = shims.find(base_name);
  if (it != shims.end()) return it->second->name;
  sqlite3_vfs* base = sqlite3_vfs_find(base_name.empty() ? nullptr : base_name.c_str());
  if (base == nullptr) return NotFoundError("no SQLite VFS named \"" + base_name + "\"");
  auto shim = std::make_unique<Shim>();
  shim->base = base;
  shim->name = std::string("relight-") + base->zName;
  shim->vfs = *base;  // the other methods take the vfs pointer but not its state
  shim->vfs.zName = shim->name.c_str();
  shim->vfs.szOsFile = static_cast<int>(sizeof(ShimFile)) + base->szOsFile;
  shim->vfs.xOpen = Open;
  shim->vfs.pAppData = shim.get();
  shim->vfs.pNext = nullptr;
  if (sqlite3_vfs_register(&shim->vfs, 0) != SQLITE_OK) {
    return InternalError("cannot register the relight VFS shim");
  }
  std::string name = shim->name;
  shims.emplace(base_name, std::move(shim));
  return name;
}

}  // namespace relight::storage::internal
