#include "server/common/log.h"

#include <atomic>
#include <chrono>
#include <ctime>

namespace relight {
namespace {
std::atomic<bool> g_enabled{true};
}  // namespace

bool LogEnabled() { return g_enabled.load(std::memory_order_relaxed); }
void SetLogEnabled(bool enabled) { g_enabled.store(enabled, std::memory_order_relaxed); }

void LogLine(const char* message) {
  // Build the whole line first so concurrent lines never interleave.
  char prefix[64];
  const auto now = std::chrono::system_clock::now();
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  const int ms = static_cast<int>(
      std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%S", &tm);
  std::snprintf(prefix, sizeof prefix, "%s.%03dZ relightd: ", stamp, ms);
  std::fprintf(stderr, "%s%s\n", prefix, message);
}

}  // namespace relight
