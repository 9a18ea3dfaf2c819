// LatencyRecorder: p50/p99/max over the most recent samples (a fixed ring,
// so memory stays bounded on a server that runs for months). Thread-safe.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "server/common/mutex.h"

namespace relight::service {

class LatencyRecorder {
 public:
  explicit LatencyRecorder(std::size_t capacity = 8192) : ring_(capacity) {}

  void Record(double ms) EXCLUDES(mu_) {
    MutexLock lock(&mu_);
    ring_[next_ % ring_.size()] = ms;
    ++next_;
  }

  struct Summary {
    uint64_t count = 0;
    double p50_ms = 0, p99_ms = 0, max_ms = 0;
  };
  Summary Summarize() const EXCLUDES(mu_) {
    std::vector<double> v;
    Summary s;
    {
      MutexLock lock(&mu_);
      s.count = next_;
      const std::size_t n = std::min<std::size_t>(next_, ring_.size());
      v.assign(ring_.begin(), ring_.begin() + static_cast<std::ptrdiff_t>(n));
    }
    if (v.empty()) return s;
    std::sort(v.begin(), v.end());
    auto at = [&](double q) {
      return v[std::min(v.size() - 1, static_cast<std::size_t>(q * double(v.size())))];
    };
    s.p50_ms = at(0.50);
    s.p99_ms = at(0.99);
    s.max_ms = v.back();
    return s;
  }

 private:
  mutable Mutex mu_;
  std::vector<double> ring_ GUARDED_BY(mu_);
  uint64_t next_ GUARDED_BY(mu_) = 0;
};

}  // namespace relight::service
