#include "server/common/check.h"

#include <cstdio>
#include <cstdlib>

namespace relight::internal {

void CheckFailed(const char* file, int line, const char* condition, const std::string& values) {
  // One fprintf, so lines from two threads failing at once do not interleave.
  std::fprintf(stderr, "relight: CHECK failed at %s:%d: %s%s%s%s\n", file, line, condition,
               values.empty() ? "" : " (", values.c_str(), values.empty() ? "" : ")");
  std::abort();
}

}  // namespace relight::internal
