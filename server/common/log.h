// One log line per event, to standard error: "2026-12-12T08:30:01.123Z relightd: <message>".
// Thread-safe (one fprintf per line; stderr is unbuffered). printf-style so a
// call site reads like the line it writes.
#pragma once

#include <cstdio>

namespace relight {

bool LogEnabled();
void SetLogEnabled(bool enabled);  // tests silence routine lines

}  // namespace relight

#define RELIGHT_LOG(...)                                                       \
  do {                                                                         \
    if (::relight::LogEnabled()) {                                             \
      char relight_log_line_[1024];                                            \
      std::snprintf(relight_log_line_, sizeof relight_log_line_, __VA_ARGS__); \
      ::relight::LogLine(relight_log_line_);                                   \
    }                                                                          \
  } while (0)

namespace relight {
void LogLine(const char* message);
}  // namespace relight
