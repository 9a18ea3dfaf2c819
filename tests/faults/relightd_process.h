// A real relightd process for the fault tests: spawned (posix_spawn, no
// fork() inside the multithreaded test) on a free loopback port with its
// database and log in a directory the test owns, and the C++ client
// connected to it. The tests kill it (SIGKILL), restart it on the same
// database, corrupt its files between runs, and read its /proc figures.
//
// Not thread-safe: one test thread drives it (clients it hands out are
// thread-safe, like any relight::client::Client).
#pragma once

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "client/client.h"
#include "server/common/status.h"

namespace relight::faults {

class RelightdProcess {
 public:
  struct Options {
    std::string db_path;                  // REQUIRES: set
    std::string log_path;                 // stderr of every run, appended; REQUIRES: set
    std::vector<std::string> extra_args;  // more relightd flags
    // RLIMIT_FSIZE of the server (0 = inherit): it is started through
    // relight_fault_launcher, which sets the limit and ignores SIGXFSZ, so a
    // write past the limit fails with EFBIG as on a full disk.
    int64_t file_size_limit_bytes = 0;
  };

  explicit RelightdProcess(Options options);
  ~RelightdProcess();  // SIGKILL if still running
  RelightdProcess(const RelightdProcess&) = delete;
  RelightdProcess& operator=(const RelightdProcess&) = delete;

  // Spawns relightd and waits (up to `timeout`) for its "listening on" log
  // line, then connects client(). REQUIRES: not running. Errors: the spawn's
  // errno, or the log's tail when the server exits or never listens.
  Status Start(std::chrono::seconds timeout = std::chrono::seconds(60));
  // SIGKILL and reap. No-op when not running.
  void Kill();
  // SIGTERM (graceful shutdown) and reap; returns the exit code, or 128 +
  // signal when it was killed by one (SIGKILL after `timeout`).
  int Stop(std::chrono::seconds timeout = std::chrono::seconds(60));
  bool running() const { return pid_ > 0; }

  pid_t pid() const { return pid_; }
  int port() const { return port_; }
  client::Client& client() { return *client_; }
  // A client on its own channel (its own TCP connection).
  std::unique_ptr<client::Client> NewClient() const;
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }

  // The whole log of every run so far.
  std::string Log() const;
  // Open file descriptors (entries of /proc/PID/fd) and resident set size
  // (VmRSS of /proc/PID/status); -1 if unreadable.
  int OpenFds() const;
  int64_t RssBytes() const;

 private:
  Options options_;
  pid_t pid_ = -1;
  int port_ = 0;
  std::unique_ptr<client::Client> client_;
};

// Size of a file in bytes, -1 if it does not exist.
int64_t FileSize(const std::string& path);

// Watches a scene (WatchScene) until `done(status)` holds or the stream
// ends; returns the last status seen. DEADLINE_EXCEEDED after `timeout`.
StatusOr<v1::SceneStatus> WatchUntil(client::Client& client, const std::string& scene_id,
                                     const std::function<bool(const v1::SceneStatus&)>& done,
                                     std::chrono::seconds timeout = std::chrono::seconds(120));

// True when built with AddressSanitizer or ThreadSanitizer (memory and time
// bounds are looser). GCC defines __SANITIZE_ADDRESS__/__SANITIZE_THREAD__;
// clang 14 (CI's sanitizer build) defines neither and answers __has_feature.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define RELIGHT_UNDER_SANITIZER 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define RELIGHT_UNDER_SANITIZER 1
#endif
#endif
#ifdef RELIGHT_UNDER_SANITIZER
constexpr bool kUnderSanitizer = true;
#else
constexpr bool kUnderSanitizer = false;
#endif

}  // namespace relight::faults
