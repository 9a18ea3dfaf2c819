// SolveBatcher: dynamic batching of relight solves.
//
// Requests for the same scene (the same RadiositySystem) that arrive within a
// short window are coalesced into one multi-right-hand-side solve
// (RadiositySystem::SolveColumns), which reads each channel's factor once for
// the whole batch instead of once per request (the measured cost per request
// is docs/performance.md's "batch k / single" columns). A batch is closed when it is
// full (max_batch) or when its oldest request has waited `window`; the window
// is a latency ceiling, not a delay floor, for a full batch. After a batch of
// a scene finishes with requests still queued, the next one for that scene
// also stays open for `window` from that moment: the clients just answered
// usually send their next request within it, so concurrent streams keep
// meeting in one batch instead of splitting into two that alternate
// (docs/performance.md, "Serving"). A request queued behind a running batch therefore
// waits for that batch plus at most one window.
//
// Threading: Submit may be called from any thread (gRPC reactors). Solves run
// on the batcher's own worker threads, never on the caller's; `done` runs on a
// worker thread and must not block for long. A request whose deadline passes
// before its batch runs is answered DEADLINE_EXCEEDED and leaves the batch.
// The destructor (or Shutdown) answers every pending request CANCELLED and
// joins the workers. Not copyable.
#pragma once

#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <span>
#include <thread>
#include <vector>

#include "server/common/mutex.h"
#include "server/common/status.h"
#include "server/engine/radiosity_system.h"

namespace relight::service {

class SolveBatcher {
 public:
  using Clock = std::chrono::steady_clock;

  struct Options {
    std::chrono::microseconds window{1000};
    int max_batch = 64;
    int num_workers = 1;  // each solve already uses every BLAS thread
  };

  // Called once per request with the batch's outcome and the number of
  // requests solved together (0 when the request never reached a solve).
  using Done = std::function<void(const Status& status, int batch_size)>;

  explicit SolveBatcher(const Options& options);
  ~SolveBatcher();
  SolveBatcher(const SolveBatcher&) = delete;
  SolveBatcher& operator=(const SolveBatcher&) = delete;

  // Queues a solve of `emission` with `system`, writing the radiosity into
  // `radiosity`; `done` is called exactly once, on a worker thread (or on
  // the caller's when the batcher is shutting down), after `radiosity` is
  // written (OK) or with the reason it was not (DEADLINE_EXCEEDED,
  // CANCELLED, RESOURCE_EXHAUSTED).
  // REQUIRES: both spans hold 3 * system->num_patches() values (CHECKed) and
  // stay valid until `done` runs; every emission value non-negative and
  // finite (validated by the caller: PlanRelight).
  void Submit(std::shared_ptr<const engine::RadiositySystem> system,
              std::span<const float> emission, std::span<float> radiosity,
              Clock::time_point deadline, Done done) EXCLUDES(mu_);

  // Answers everything pending CANCELLED and stops the workers. Idempotent.
  void Shutdown() EXCLUDES(mu_);

  struct Stats {
    uint64_t batches = 0;
    uint64_t requests = 0;
    uint64_t max_batch = 0;
    uint64_t deadline_dropped = 0;
    uint64_t pending = 0;
  };
  Stats stats() const EXCLUDES(mu_);

 private:
  struct Pending {
    std::span<const float> emission;
    std::span<float> radiosity;
    Clock::time_point enqueued;
    Clock::time_point deadline;
    Done done;
  };
  struct Queue {
    std::shared_ptr<const engine::RadiositySystem> system;
    std::deque<Pending> pending;
    bool running = false;               // a worker is solving a batch of this queue
    Clock::time_point last_finished{};  // when its previous batch finished
  };

  void WorkerLoop() EXCLUDES(mu_);
  // The queue to run now, or null; sets *wake_at to the next time a queue
  // becomes due.
  Queue* PickDue(Clock::time_point now, Clock::time_point* wake_at) REQUIRES(mu_);

  const Options options_;

  mutable Mutex mu_;
  CondVar cv_;
  bool stopping_ GUARDED_BY(mu_) = false;
  std::map<const engine::RadiositySystem*, Queue> queues_ GUARDED_BY(mu_);
  Stats stats_ GUARDED_BY(mu_);
  // Started by the constructor, joined and cleared by Shutdown (after
  // stopping_ is set, outside mu_): never touched by two threads at once.
  std::vector<std::thread> workers_;
};

}  // namespace relight::service
