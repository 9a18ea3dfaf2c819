#include "tests/bench/storage_section.h"

#include <fcntl.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <unistd.h>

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
#include "storage/sqlite_scene_store.h"

namespace relight::bench {
namespace {

using Clock = std::chrono::steady_clock;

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

struct DiskFigures {
  double write_mbps = 0, read_mbps = 0;
};

// Sequential write (8 MiB write() calls, then fsync) and cold read of a file
// of `bytes` bytes: the ceiling the cache is judged against.
DiskFigures MeasureDisk(const std::string& path, const void* data, std::size_t bytes) {
  constexpr std::size_t kBlock = std::size_t{8} << 20;
  DiskFigures d;
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) Fail("cannot create " + path);
  auto t0 = Clock::now();
  const auto* p = static_cast<const char*>(data);
  for (std::size_t off = 0; off < bytes;) {
    const ssize_t n = ::write(fd, p + off, std::min(kBlock, bytes - off));
    if (n <= 0) Fail("write " + path + ": " + std::strerror(errno));
    off += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) Fail("fsync " + path);
  d.write_mbps = double(bytes) / Since(t0) / 1e6;
  ::close(fd);
  if (!DropCache(path)) Fail("posix_fadvise(DONTNEED) failed on " + path);
  std::vector<char> buf(kBlock);
  fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  t0 = Clock::now();
  std::size_t total = 0;
  for (ssize_t n; (n = ::read(fd, buf.data(), buf.size())) > 0;)
    total += static_cast<std::size_t>(n);
  d.read_mbps = double(total) / Since(t0) / 1e6;
  ::close(fd);
  ::unlink(path.c_str());
  return d;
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
  const DiskFigures disk = MeasureDisk(dir + "/disk-probe", factor.data().data(), bytes);

  CommitTimer timer;
  storage::SqliteSceneStore::Options opts;
  opts.hooks = &timer;
  double put_s = 0, rows_s = 0;
  {
    auto store = storage::SqliteSceneStore::Open(db, opts);
    Check(store.status(), "open");
    Check((*store)->PutScene({"bench", "bench", std::string(1000, 's'), std::string(1000, 'p')}),
          "put scene");
    const auto t0 = Clock::now();
    Check((*store)->PutFactor("bench", sys, {}), "put factor");
    put_s = Since(t0);
    rows_s = std::chrono::duration<double>(timer.at - t0).count();
    for (int i = 0; i < o.small_scenes; ++i) {
      // append(), not "s" + ...: GCC 12 at -O3 warns (-Wrestrict) on that.
      Check((*store)->PutScene({std::string("s").append(std::to_string(i)), "small scene",
                                std::string(2000, 'x'), std::string(4000, 'y')}),
            "put small scene");
    }
  }  // close: checkpoints the WAL into the main file
  const bool cold = DropCache(db);

  double open_s = 0, list_s = 0, get_cold_s = 0, get_warm_s = 0;
  std::size_t listed = 0;
  {
    auto t0 = Clock::now();
    auto store = storage::SqliteSceneStore::Open(db, {});
    Check(store.status(), "reopen");
    open_s = Since(t0);
    t0 = Clock::now();
    auto list = (*store)->List();
    Check(list.status(), "list");
    list_s = Since(t0);
    listed = list->size();
    t0 = Clock::now();
    auto got = (*store)->GetFactor("bench");
    Check(got.status(), "get factor");
    get_cold_s = Since(t0);
    if (std::memcmp(got->system.float_systems()->at(0).factor.data().data(), factor.data().data(),
                    bytes) != 0) {
      Fail("factor read back differs");
    }
  }
  {
    auto store = storage::SqliteSceneStore::Open(db, {});
    Check(store.status(), "reopen");
    const auto t0 = Clock::now();
    Check((*store)->GetFactor("bench").status(), "get factor (warm)");
    get_warm_s = Since(t0);
  }
  // The same cold read with and without the read-ahead VFS, alternating, for
  // a same-run comparison (the median of two each).
  double ra_s[2][2] = {};
  for (int round = 0; round < 2; ++round) {
    for (int ra = 0; ra < 2; ++ra) {
      DropCache(db);
      storage::SqliteSceneStore::Options ro;
      ro.readahead = ra == 1;
      auto store = storage::SqliteSceneStore::Open(db, ro);
      Check(store.status(), "reopen");
      const auto t0 = Clock::now();
      Check((*store)->GetFactor("bench").status(), "get factor (A/B)");
      ra_s[ra][round] = Since(t0);
    }
  }
  const double on_mbps = double(bytes) / ((ra_s[1][0] + ra_s[1][1]) / 2) / 1e6;
  const double off_mbps = double(bytes) / ((ra_s[0][0] + ra_s[0][1]) / 2) / 1e6;
  struct stat st {};
  ::stat(db.c_str(), &st);

  const double put_mbps = double(bytes) / put_s / 1e6;
  const double get_mbps = double(bytes) / get_cold_s / 1e6;
  Json& j = root.Set("storage", Json());
  j.Set("dir", base);
  j.Set("factor_n", factor.n());
  j.Set("factor_bytes", bytes);
  j.Set("disk_write_mbps", disk.write_mbps);
  j.Set("disk_read_mbps", disk.read_mbps);
  j.Set("put_factor_s", put_s);
  j.Set("put_factor_rows_s", rows_s);
  j.Set("put_factor_commit_s", put_s - rows_s);
  j.Set("put_factor_mbps", put_mbps);
  j.Set("put_write_ratio", put_mbps / disk.write_mbps);
  j.Set("get_factor_cold", cold);
  j.Set("get_factor_s", get_cold_s);
  j.Set("get_factor_mbps", get_mbps);
  j.Set("get_read_ratio", get_mbps / disk.read_mbps);
  j.Set("get_factor_warm_mbps", double(bytes) / get_warm_s / 1e6);
  j.Set("get_factor_readahead_mbps", on_mbps);
  j.Set("get_factor_no_readahead_mbps", off_mbps);
  j.Set("cache_file_bytes", static_cast<std::size_t>(st.st_size));
  j.Set("listed_scenes", listed);
  j.Set("open_ms", open_s * 1e3);
  j.Set("list_ms", list_s * 1e3);
  j.Set("open_list_ms", (open_s + list_s) * 1e3);

  std::printf("storage (%s, factor n = %d, %.0f MB float):\n", base.c_str(), factor.n(),
              double(bytes) / 1e6);
  std::printf("  disk sequential: write+fsync %7.1f MB/s, cold read %7.1f MB/s\n", disk.write_mbps,
              disk.read_mbps);
  std::printf(
      "  put factor  %6.2f s = %7.1f MB/s = %5.1f%% of disk write "
      "(rows %.2f s, commit+checkpoint %.2f s)\n",
      put_s, put_mbps, 100 * put_mbps / disk.write_mbps, rows_s, put_s - rows_s);
  std::printf("  get factor  %6.2f s = %7.1f MB/s = %5.1f%% of disk read (%s); warm %.1f MB/s\n",
              get_cold_s, get_mbps, 100 * get_mbps / disk.read_mbps,
              cold ? "page cache dropped" : "PAGE CACHE NOT DROPPED",
              double(bytes) / get_warm_s / 1e6);
  std::printf("  get factor, cold, mean of 2: read-ahead VFS %.1f MB/s, without %.1f MB/s\n",
              on_mbps, off_mbps);
  std::printf("  open + list %zu scenes of a %.0f MB cache: %.2f ms + %.2f ms\n\n", listed,
              double(st.st_size) / 1e6, open_s * 1e3, list_s * 1e3);
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

}  // namespace relight::bench
