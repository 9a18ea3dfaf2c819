// storage_crash_writer: a helper process for the crash and multi-process
// tests. It opens a cache, writes one scene and its factor, and, if asked,
// SIGKILLs itself at an injection point, so the parent test can check what
// survives a kill -9 at that exact moment.
//
//   storage_crash_writer DB KEY N SEED MODE K [shared]
//     MODE none        write, exit 0 once PutFactor returned (acknowledged)
//     MODE chunk       kill after the K-th factor chunk row was inserted
//     MODE commit-io   kill at the K-th file write or sync after BeforeCommit
//                      (inside COMMIT: WAL frames, the WAL fsync, the
//                      checkpoint's writes into the main file and its fsync)
//     MODE commit-sync kill at the K-th fsync after BeforeCommit
//     MODE checkpoint-io kill at the K-th file write or sync after PutFactor
//                      returned (the factor is acknowledged): the checkpoint
//                      copying the WAL into the main file, on close
//     MODE open        only open; exit 3 if refused with FAILED_PRECONDITION
//   "shared" opens with exclusive_process = false.
//
// Faults are injected from outside the code under test: through StoreHooks
// and through a SQLite VFS that wraps the default one and counts xWrite and
// xSync calls (the LevelDB "fault-injecting Env" pattern).
#include <signal.h>
#include <sqlite3.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "storage/sqlite_scene_store.h"
#include "tests/storage/storage_test_util.h"

namespace {

enum class Mode { kNone, kChunk, kCommitIo, kCommitSync, kCheckpointIo, kOpen };

Mode g_mode = Mode::kNone;
long g_k = 0;
bool g_in_commit = false;
bool g_after_ack = false;
long g_ios = 0, g_syncs = 0, g_chunks = 0, g_ack_ios = 0;

[[noreturn]] void Die() {
  kill(getpid(), SIGKILL);
  std::abort();
}

// --- a VFS shim over the default VFS -------------------------------------
sqlite3_vfs* g_real_vfs = nullptr;
sqlite3_vfs g_vfs;
sqlite3_io_methods g_methods[4];  // one shim table per io_methods version

struct ShimFile {
  sqlite3_file base;
  sqlite3_file* real() { return reinterpret_cast<sqlite3_file*>(this + 1); }
};
ShimFile* Shim(sqlite3_file* f) { return reinterpret_cast<ShimFile*>(f); }
// The real file's methods (the unix VFS uses several tables: databases,
// journals, the no-lock variant); the shim forwards to whichever it got.
const sqlite3_io_methods* M(sqlite3_file* f) { return Shim(f)->real()->pMethods; }

void CountIo(bool sync) {
  if (g_after_ack) {
    ++g_ack_ios;
    if (g_mode == Mode::kCheckpointIo && g_ack_ios == g_k) Die();
    return;
  }
  if (!g_in_commit) return;
  ++g_ios;
  g_syncs += sync ? 1 : 0;
  if (g_mode == Mode::kCommitIo && g_ios == g_k) Die();
  if (g_mode == Mode::kCommitSync && sync && g_syncs == g_k) Die();
}

int ShimClose(sqlite3_file* f) { return M(f)->xClose(Shim(f)->real()); }
int ShimRead(sqlite3_file* f, void* p, int n, sqlite3_int64 off) {
  return M(f)->xRead(Shim(f)->real(), p, n, off);
}
int ShimWrite(sqlite3_file* f, const void* p, int n, sqlite3_int64 off) {
  CountIo(false);
  return M(f)->xWrite(Shim(f)->real(), p, n, off);
}
int ShimTruncate(sqlite3_file* f, sqlite3_int64 size) {
  return M(f)->xTruncate(Shim(f)->real(), size);
}
int ShimSync(sqlite3_file* f, int flags) {
  CountIo(true);
  return M(f)->xSync(Shim(f)->real(), flags);
}
int ShimFileSize(sqlite3_file* f, sqlite3_int64* size) {
  return M(f)->xFileSize(Shim(f)->real(), size);
}
int ShimLock(sqlite3_file* f, int l) { return M(f)->xLock(Shim(f)->real(), l); }
int ShimUnlock(sqlite3_file* f, int l) { return M(f)->xUnlock(Shim(f)->real(), l); }
int ShimCheckReserved(sqlite3_file* f, int* out) {
  return M(f)->xCheckReservedLock(Shim(f)->real(), out);
}
int ShimFileControl(sqlite3_file* f, int op, void* arg) {
  return M(f)->xFileControl(Shim(f)->real(), op, arg);
}
int ShimSectorSize(sqlite3_file* f) { return M(f)->xSectorSize(Shim(f)->real()); }
int ShimDeviceCharacteristics(sqlite3_file* f) {
  return M(f)->xDeviceCharacteristics(Shim(f)->real());
}
int ShimShmMap(sqlite3_file* f, int pg, int sz, int extend, void volatile** p) {
  return M(f)->xShmMap(Shim(f)->real(), pg, sz, extend, p);
}
int ShimShmLock(sqlite3_file* f, int offset, int n, int flags) {
  return M(f)->xShmLock(Shim(f)->real(), offset, n, flags);
}
void ShimShmBarrier(sqlite3_file* f) { M(f)->xShmBarrier(Shim(f)->real()); }
int ShimShmUnmap(sqlite3_file* f, int del) { return M(f)->xShmUnmap(Shim(f)->real(), del); }
int ShimFetch(sqlite3_file* f, sqlite3_int64 off, int n, void** p) {
  return M(f)->xFetch(Shim(f)->real(), off, n, p);
}
int ShimUnfetch(sqlite3_file* f, sqlite3_int64 off, void* p) {
  return M(f)->xUnfetch(Shim(f)->real(), off, p);
}

int ShimOpen(sqlite3_vfs*, sqlite3_filename name, sqlite3_file* f, int flags, int* out_flags) {
  ShimFile* s = Shim(f);
  const int rc = g_real_vfs->xOpen(g_real_vfs, name, s->real(), flags, out_flags);
  const sqlite3_io_methods* m = s->real()->pMethods;
  if (m == nullptr) {
    f->pMethods = nullptr;
    return rc;
  }
  const int v = m->iVersion < 1 ? 1 : m->iVersion > 3 ? 3 : m->iVersion;
  f->pMethods = &g_methods[v];
  return rc;
}

void RegisterShim() {
  for (int v = 1; v <= 3; ++v) {
    g_methods[v] = sqlite3_io_methods{v,
                                      ShimClose,
                                      ShimRead,
                                      ShimWrite,
                                      ShimTruncate,
                                      ShimSync,
                                      ShimFileSize,
                                      ShimLock,
                                      ShimUnlock,
                                      ShimCheckReserved,
                                      ShimFileControl,
                                      ShimSectorSize,
                                      ShimDeviceCharacteristics,
                                      ShimShmMap,
                                      ShimShmLock,
                                      ShimShmBarrier,
                                      ShimShmUnmap,
                                      ShimFetch,
                                      ShimUnfetch};
  }
  g_real_vfs = sqlite3_vfs_find(nullptr);
  g_vfs = *g_real_vfs;
  g_vfs.zName = "relight-fault";
  g_vfs.szOsFile = static_cast<int>(sizeof(ShimFile)) + g_real_vfs->szOsFile;
  g_vfs.xOpen = ShimOpen;
  g_vfs.pNext = nullptr;
  sqlite3_vfs_register(&g_vfs, 0);
}

class KillHooks : public relight::storage::StoreHooks {
 public:
  void AfterChunkWritten(std::string_view, std::string_view role, int64_t) override {
    if (role.substr(0, 7) != "factor/") return;
    ++g_chunks;
    if (g_mode == Mode::kChunk && g_chunks == g_k) Die();
  }
  void BeforeCommit(std::string_view) override {
    if (writing_factor) g_in_commit = true;
  }
  bool writing_factor = false;
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 7) {
    std::fprintf(stderr, "usage: %s DB KEY N SEED MODE K [shared]\n", argv[0]);
    return 2;
  }
  const std::string db = argv[1], key = argv[2], mode = argv[5];
  const int n = std::atoi(argv[3]);
  const auto seed = static_cast<uint64_t>(std::atoll(argv[4]));
  g_k = std::atol(argv[6]);
  const bool shared = argc > 7 && std::string(argv[7]) == "shared";
  if (mode == "none")
    g_mode = Mode::kNone;
  else if (mode == "chunk")
    g_mode = Mode::kChunk;
  else if (mode == "commit-io")
    g_mode = Mode::kCommitIo;
  else if (mode == "commit-sync")
    g_mode = Mode::kCommitSync;
  else if (mode == "checkpoint-io")
    g_mode = Mode::kCheckpointIo;
  else if (mode == "open")
    g_mode = Mode::kOpen;
  else
    return 2;
  RegisterShim();
  KillHooks hooks;
  relight::storage::SqliteSceneStore::Options o;
  o.vfs = "relight-fault";
  o.hooks = &hooks;
  o.exclusive_process = !shared;
  o.busy_timeout_ms = 20000;
  auto store = relight::storage::SqliteSceneStore::Open(db, o);
  if (!store.ok()) {
    std::fprintf(stderr, "crash_writer: %s\n", store.status().ToString().c_str());
    return store.status().code() == relight::StatusCode::kFailedPrecondition ? 3 : 1;
  }
  if (g_mode == Mode::kOpen) return 0;
  relight::Status st = relight::storage::testing::PutRecord(
      **store, relight::storage::testing::MakeRecord(key, 1000, 1000, seed));
  if (!st.ok()) {
    std::fprintf(stderr, "crash_writer: %s\n", st.ToString().c_str());
    return 1;
  }
  const relight::engine::RadiositySystem sys =
      relight::storage::testing::FabricatedSystem<float>(n, 8, 1, seed);
  hooks.writing_factor = true;
  st = relight::record::PutFactor(**store, key, sys, {});
  g_in_commit = false;
  if (std::getenv("CRASH_WRITER_VERBOSE") != nullptr) {
    std::fprintf(stderr, "crash_writer: %ld writes/syncs, %ld syncs, %ld chunks after commit\n",
                 g_ios, g_syncs, g_chunks);
  }
  if (!st.ok()) {
    std::fprintf(stderr, "crash_writer: %s\n", st.ToString().c_str());
    return 1;
  }
  // Acknowledged. Closing checkpoints the WAL into the main file.
  g_after_ack = true;
  store->reset();
  if (std::getenv("CRASH_WRITER_VERBOSE") != nullptr) {
    std::fprintf(stderr, "crash_writer: %ld writes/syncs after the acknowledgement\n", g_ack_ios);
  }
  // A kill point past the end never fired.
  return g_mode == Mode::kNone ? 0 : 4;
}
