#include "tests/bench/storage_section.h"

#include <fcntl.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <random>
#include <vector>

#include "server/engine/huge_buffer.h"
#include "server/engine/radiosity_system.h"
#include "server/record/record_codec.h"
#include "storage/sqlite_scene_store.h"

namespace relight::bench {
namespace {

using Clock = std::chrono::steady_clock;

// A scene half of two opaque streams, as the record codec lays one out.
struct SceneBlobs {
  std::string key, name, scene, patches;
};
Status PutScene(storage::SceneStore& store, const SceneBlobs& r) {
  const storage::StreamRef streams[] = {
      storage::StreamOf("scene", storage::StreamKind::kScene, r.scene),
      storage::StreamOf("patches", storage::StreamKind::kPatches, r.patches)};
  return store.PutScene(r.key, r.name, streams);
}

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

[[noreturn]] void Fail(const std::string& what) {
  std::fprintf(stderr, "relight-bench storage: %s\n", what.c_str());
  std::exit(1);
}

void Check(const Status& st, const char* what) {
  if (!st.ok()) Fail(std::string(what) + ": " + st.ToString());
}

// Evicts a file's pages from the page cache (they must be clean: fsync
// first), so the next read comes from the disk. Returns false if the kernel
// refused.
bool DropCache(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  const bool ok = ::fdatasync(fd) == 0 && ::posix_fadvise(fd, 0, 0, POSIX_FADV_DONTNEED) == 0;
  ::close(fd);
  return ok;
}

// Sequential write of `bytes` bytes in 8 MiB write() calls, then fsync: the
// ceiling PutFactor is judged against. Leaves the file for ReadColdMbps.
double WriteMbps(const std::string& path, const void* data, std::size_t bytes) {
  constexpr std::size_t kBlock = std::size_t{8} << 20;
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) Fail("cannot create " + path);
  const auto t0 = Clock::now();
  const auto* p = static_cast<const char*>(data);
  for (std::size_t off = 0; off < bytes;) {
    const ssize_t n = ::write(fd, p + off, std::min(kBlock, bytes - off));
    if (n <= 0) Fail("write " + path + ": " + std::strerror(errno));
    off += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) Fail("fsync " + path);
  const double mbps = double(bytes) / Since(t0) / 1e6;
  ::close(fd);
  return mbps;
}

// Sequential read of the whole file in 8 MiB read() calls after dropping its
// pages: the ceiling GetFactor is judged against.
double ReadColdMbps(const std::string& path) {
  constexpr std::size_t kBlock = std::size_t{8} << 20;
  if (!DropCache(path)) Fail("posix_fadvise(DONTNEED) failed on " + path);
  std::vector<char> buf(kBlock);
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) Fail("cannot open " + path);
  const auto t0 = Clock::now();
  std::size_t total = 0;
  for (ssize_t n; (n = ::read(fd, buf.data(), buf.size())) > 0;)
    total += static_cast<std::size_t>(n);
  const double mbps = double(total) / Since(t0) / 1e6;
  ::close(fd);
  return mbps;
}

// The same read into fresh memory (a new HugeBuffer, as GetFactor's
// destination is): adds what taking new pages costs on this machine.
double ReadColdIntoNewMemoryMbps(const std::string& path, std::size_t bytes) {
  constexpr std::size_t kBlock = std::size_t{8} << 20;
  if (!DropCache(path)) Fail("posix_fadvise(DONTNEED) failed on " + path);
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) Fail("cannot open " + path);
  const auto t0 = Clock::now();
  engine::HugeBuffer<char> buf(bytes);
  std::size_t total = 0;
  for (ssize_t n; total < bytes &&
                  (n = ::read(fd, buf.data() + total, std::min(kBlock, bytes - total))) > 0;) {
    total += static_cast<std::size_t>(n);
  }
  const double mbps = double(total) / Since(t0) / 1e6;
  ::close(fd);
  return mbps;
}

// "3: 4761 4927 5373": how many, then each.
std::string Runs(const std::vector<double>& v) {
  std::string out = std::to_string(v.size()) + ":";
  // append(), not " " + ...: GCC 12 at -O3 warns (-Wrestrict) on that.
  for (const double x : v) out.append(" ").append(std::to_string(std::lround(x)));
  return out;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.size() % 2 == 1 ? v[v.size() / 2] : (v[v.size() / 2 - 1] + v[v.size() / 2]) / 2;
}

// A float system whose factor has about `bytes` bytes of random contents
// (storage does not care what the numbers are; FromParts checks structure).
engine::RadiositySystem MakeSystem(int64_t bytes) {
  const int n = static_cast<int>(std::sqrt(2.0 * double(bytes) / sizeof(float)));
  engine::ChannelSystem<float> cs;
  for (int i = 0; i < n; ++i) cs.active.push_back(i);
  cs.sqrt_d.assign(static_cast<std::size_t>(n), 1.5f);
  engine::HugeBuffer<float> rfp(engine::RfpCholesky<float>::PackedSize(n));
  std::mt19937_64 rng(1);
  auto* w = reinterpret_cast<uint64_t*>(rfp.data());
  for (std::size_t i = 0; i < rfp.size_bytes() / 8; ++i) w[i] = rng();
  cs.factor = std::move(engine::RfpCholesky<float>::FromRfpArray(n, true, std::move(rfp)).value());
  engine::AssemblyReport report;
  report.num_factors = 1;
  std::vector<engine::ChannelSystem<float>> systems;
  systems.push_back(std::move(cs));
  return std::move(
      engine::RadiositySystem::FromParts<float>(n, report, std::move(systems)).value());
}

class CommitTimer : public storage::StoreHooks {
 public:
  void BeforeCommit(std::string_view) override { at = Clock::now(); }
  Clock::time_point at;
};

// The open + list target measured on a cache of o.cache_gb GB rather than
// argued from a small one: copies of `sys` under new keys (plus the small
// scenes) until the file is that large, then Open (pages dropped) + List.
void RunLargeCache(const std::string& dir, const engine::RadiositySystem& sys,
                   const StorageBenchOptions& o, Json& j) {
  const std::string db = dir + "/large.db";
  const auto target = static_cast<int64_t>(o.cache_gb * 1e9);
  const auto t0 = Clock::now();
  {
    auto store = storage::SqliteSceneStore::Open(db, {});
    Check(store.status(), "open large cache");
    for (int i = 0; i < o.small_scenes; ++i) {
      Check(PutScene(**store, {std::string("s").append(std::to_string(i)), "small scene",
                               std::string(2000, 'x'), std::string(4000, 'y')}),
            "put small scene");
    }
    for (int i = 0;; ++i) {
      struct stat st {};
      ::stat(db.c_str(), &st);
      if (st.st_size >= target) break;
      const std::string key = std::string("f").append(std::to_string(i));
      Check(PutScene(**store, {key, "factor copy", std::string(1000, 's'), std::string(1000, 'p')}),
            "put scene");
      Check(record::PutFactor(**store, key, sys, {}), "put factor");
    }
  }
  const double fill_s = Since(t0);
  if (!DropCache(db)) Fail("posix_fadvise(DONTNEED) failed on " + db);
  auto t1 = Clock::now();
  auto store = storage::SqliteSceneStore::Open(db, {});
  Check(store.status(), "reopen large cache");
  const double open_s = Since(t1);
  t1 = Clock::now();
  auto list = (*store)->List();
  Check(list.status(), "list large cache");
  const double list_s = Since(t1);
  struct stat st {};
  ::stat(db.c_str(), &st);
  Json& l = j.Set("large_cache", Json());
  l.Set("file_bytes", static_cast<std::size_t>(st.st_size));
  l.Set("listed_scenes", list->size());
  l.Set("fill_s", fill_s);
  l.Set("open_ms", open_s * 1e3);
  l.Set("list_ms", list_s * 1e3);
  l.Set("open_list_ms", (open_s + list_s) * 1e3);
  std::printf(
      "  open + list %zu scenes of a %.2f GB cache (written in %.0f s, pages dropped): "
      "%.2f ms + %.2f ms\n",
      list->size(), double(st.st_size) / 1e9, fill_s, open_s * 1e3, list_s * 1e3);
}  // the caller removes the directory

}  // namespace

void RunStorageSection(const StorageBenchOptions& o, Json& root) {
  std::string base = o.dir;
  if (base.empty()) {
    const char* t = std::getenv("TMPDIR");
    base = t != nullptr && *t != 0 ? t : "/tmp";
  }
  std::string tmpl = base + "/relight-bench-storage-XXXXXX";
  if (::mkdtemp(tmpl.data()) == nullptr) Fail("mkdtemp in " + base);
  const std::string dir = tmpl;
  const std::string db = dir + "/cache.db";

  const engine::RadiositySystem sys = MakeSystem(o.factor_bytes);
  const auto& factor = sys.float_systems()->at(0).factor;
  const std::size_t bytes = factor.data().size_bytes();
  const std::string probe = dir + "/disk-probe";  // + round
  // Writes alternate like the reads below: a new probe file, then PutFactor
  // of the same bytes under a new key. Both write to new places on the disk
  // (the probes and the factors are all kept until the end: rewriting a file
  // just truncated reuses blocks the host has cached, and measures 2-3x
  // faster here than new data does).
  constexpr int kWriteRounds = 3;
  std::vector<double> disk_write, put_mbps_runs, rows_runs, commit_runs;
  CommitTimer timer;
  storage::SqliteSceneStore::Options opts;
  opts.hooks = &timer;
  {
    auto store = storage::SqliteSceneStore::Open(db, opts);
    Check(store.status(), "open");
    for (int r = 0; r < kWriteRounds; ++r) {
      disk_write.push_back(WriteMbps(probe + std::to_string(r), factor.data().data(), bytes));
      const std::string key = r == 0 ? "bench" : std::string("bench-").append(std::to_string(r));
      Check(PutScene(**store, {key, "bench", std::string(1000, 's'), std::string(1000, 'p')}),
            "put scene");
      const auto t0 = Clock::now();
      Check(record::PutFactor(**store, key, sys, {}), "put factor");
      const double put_s = Since(t0);
      put_mbps_runs.push_back(double(bytes) / put_s / 1e6);
      rows_runs.push_back(std::chrono::duration<double>(timer.at - t0).count());
      commit_runs.push_back(put_s - rows_runs.back());
    }
    for (int i = 0; i < o.small_scenes; ++i) {
      // append(), not "s" + ...: GCC 12 at -O3 warns (-Wrestrict) on that.
      Check(PutScene(**store, {std::string("s").append(std::to_string(i)), "small scene",
                               std::string(2000, 'x'), std::string(4000, 'y')}),
            "put small scene");
    }
  }  // close: checkpoints the WAL into the main file
  const double disk_write_mbps = Median(disk_write);
  const double put_mbps = Median(put_mbps_runs);

  double open_s = 0, list_s = 0;
  std::size_t listed = 0;
  int read_threads = 0;
  {
    if (!DropCache(db)) Fail("posix_fadvise(DONTNEED) failed on " + db);
    auto t0 = Clock::now();
    auto store = storage::SqliteSceneStore::Open(db, {});
    Check(store.status(), "reopen");
    open_s = Since(t0);
    t0 = Clock::now();
    auto list = (*store)->List();
    Check(list.status(), "list");
    list_s = Since(t0);
    listed = list->size();
    read_threads = (*store)->read_threads();
  }
  // One cold GetFactor (the cache file's pages dropped, a new store) in
  // seconds; the first also checks the bytes.
  auto get_cold = [&](const storage::SqliteSceneStore::Options& ro, bool check) {
    if (!DropCache(db)) Fail("posix_fadvise(DONTNEED) failed on " + db);
    auto store = storage::SqliteSceneStore::Open(db, ro);
    Check(store.status(), "reopen");
    const auto t0 = Clock::now();
    auto got = record::GetFactor(**store, "bench");
    const double s = Since(t0);
    Check(got.status(), "get factor");
    if (check && std::memcmp(got->system.float_systems()->at(0).factor.data().data(),
                             factor.data().data(), bytes) != 0) {
      Fail("factor read back differs");
    }
    return s;
  };
  // The disk and the factor read alternate, so that both see the same state
  // of a shared host (whose own cache makes "cold" reads of recently written
  // files fast and variable): medians of kRounds each.
  constexpr int kRounds = 5;
  std::vector<double> disk_read, disk_read_new, get_mbps_runs;
  for (int r = 0; r < kRounds; ++r) {
    disk_read.push_back(ReadColdMbps(probe + "0"));
    get_mbps_runs.push_back(double(bytes) / get_cold({}, r == 0) / 1e6);
    disk_read_new.push_back(ReadColdIntoNewMemoryMbps(probe + "0", bytes));
  }
  for (int r = 0; r < kWriteRounds; ++r) ::unlink((probe + std::to_string(r)).c_str());
  const double disk_read_mbps = Median(disk_read);
  const double disk_read_new_mbps = Median(disk_read_new);
  const double get_mbps = Median(get_mbps_runs);
  double get_warm_s = 0;
  {
    auto store = storage::SqliteSceneStore::Open(db, {});
    Check(store.status(), "reopen");
    Check(record::GetFactor(**store, "bench").status(), "get factor (warm-up)");
    const auto t0 = Clock::now();
    Check(record::GetFactor(**store, "bench").status(), "get factor (warm)");
    get_warm_s = Since(t0);
  }
  // Same-run comparison, alternating, medians of 3: the default and one
  // reading thread (Options::read_threads = 1).
  storage::SqliteSceneStore::Options one_thread;
  one_thread.read_threads = 1;
  std::vector<double> default_runs, one_thread_runs;
  for (int round = 0; round < 3; ++round) {
    default_runs.push_back(double(bytes) / get_cold({}, false) / 1e6);
    one_thread_runs.push_back(double(bytes) / get_cold(one_thread, false) / 1e6);
  }
  struct stat st {};
  ::stat(db.c_str(), &st);

  Json& j = root.Set("storage", Json());
  j.Set("dir", base);
  j.Set("factor_n", factor.n());
  j.Set("factor_bytes", bytes);
  j.Set("disk_write_mbps", disk_write_mbps);
  j.Set("disk_read_mbps", disk_read_mbps);
  j.Set("disk_read_first_mbps", disk_read[0]);
  j.Set("disk_read_new_memory_mbps", disk_read_new_mbps);
  j.Set("disk_write_first_mbps", disk_write[0]);
  j.Set("put_factor_s", double(bytes) / put_mbps / 1e6);
  j.Set("put_factor_first_mbps", put_mbps_runs[0]);
  j.Set("put_factor_rows_s", Median(rows_runs));
  j.Set("put_factor_commit_s", Median(commit_runs));
  j.Set("put_factor_mbps", put_mbps);
  j.Set("put_write_ratio", put_mbps / disk_write_mbps);
  j.Set("read_threads", read_threads);
  j.Set("get_factor_s", double(bytes) / get_mbps / 1e6);
  j.Set("get_factor_mbps", get_mbps);
  j.Set("get_factor_first_mbps", get_mbps_runs[0]);
  j.Set("get_read_ratio", get_mbps / disk_read_mbps);
  j.Set("get_factor_warm_mbps", double(bytes) / get_warm_s / 1e6);
  j.Set("get_factor_default_mbps", Median(default_runs));
  j.Set("get_factor_one_thread_mbps", Median(one_thread_runs));
  j.Set("cache_file_bytes", static_cast<std::size_t>(st.st_size));
  j.Set("listed_scenes", listed);
  j.Set("open_ms", open_s * 1e3);
  j.Set("list_ms", list_s * 1e3);
  j.Set("open_list_ms", (open_s + list_s) * 1e3);

  std::printf("storage (%s, factor n = %d, %.0f MB float):\n", base.c_str(), factor.n(),
              double(bytes) / 1e6);
  std::printf("  disk, 8 MiB calls: write+fsync %.1f MB/s (median of %s)\n", disk_write_mbps,
              Runs(disk_write).c_str());
  std::printf(
      "  put factor %.1f MB/s = %5.1f%% of disk write (median of %s, alternating with the disk;"
      " rows %.2f s, commit+checkpoint %.2f s)\n",
      put_mbps, 100 * put_mbps / disk_write_mbps, Runs(put_mbps_runs).c_str(), Median(rows_runs),
      Median(commit_runs));
  std::printf("  disk, 8 MiB calls: cold read %.1f MB/s (median of %s)\n", disk_read_mbps,
              Runs(disk_read).c_str());
  std::printf("  the same read into a new 500 MB buffer: %.1f MB/s (median of %s)\n",
              disk_read_new_mbps, Runs(disk_read_new).c_str());
  std::printf(
      "  get factor, cold, %d threads: %.1f MB/s = %5.1f%% of disk read, %.1f%% of the read into"
      " new memory (median of %s, alternating with the disk); warm %.1f MB/s\n",
      read_threads, get_mbps, 100 * get_mbps / disk_read_mbps, 100 * get_mbps / disk_read_new_mbps,
      Runs(get_mbps_runs).c_str(), double(bytes) / get_warm_s / 1e6);
  std::printf(
      "  get factor, cold, alternating: %d threads %.1f MB/s (median of %s), one thread "
      "%.1f MB/s (median of %s)\n",
      read_threads, Median(default_runs), Runs(default_runs).c_str(), Median(one_thread_runs),
      Runs(one_thread_runs).c_str());
  std::printf("  open + list %zu scenes of a %.0f MB cache: %.2f ms + %.2f ms\n", listed,
              double(st.st_size) / 1e6, open_s * 1e3, list_s * 1e3);
  if (o.cache_gb > 0) RunLargeCache(dir, sys, o, j);
  std::printf("\n");
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

}  // namespace relight::bench
