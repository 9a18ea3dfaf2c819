// Progress reporting and cooperative cancellation for long engine jobs
// (factorization now; form factors later).
//
// A CancellationToken is shared between the thread that runs a job and any
// thread that may cancel it; Cancel() and cancelled() are thread-safe and
// lock-free. The engine polls the token between blocks of work (each block is
// bounded to tens of milliseconds at the sizes relight serves), so a cancel
// takes effect promptly and the job returns CANCELLED, leaving no partial
// result behind.
#pragma once

#include <atomic>
#include <functional>

namespace relight::engine {

class CancellationToken {
 public:
  void Cancel() { cancelled_.store(true, std::memory_order_relaxed); }
  bool cancelled() const { return cancelled_.load(std::memory_order_relaxed); }

 private:
  std::atomic<bool> cancelled_{false};
};

struct JobHooks {
  // Called from the job's thread with the fraction of the work done, in
  // [0, 1], non-decreasing. Keep it cheap: it runs between compute blocks.
  std::function<void(double fraction)> progress;
  // Polled between blocks; may be null (never cancelled). Not owned.
  const CancellationToken* cancel = nullptr;

  bool cancelled() const { return cancel != nullptr && cancel->cancelled(); }
  void Report(double fraction) const {
    if (progress) progress(fraction);
  }
};

}  // namespace relight::engine
