#include "server/service/solve_batcher.h"

#include <algorithm>

#include "server/common/check.h"

namespace relight::service {

SolveBatcher::SolveBatcher(const Options& options) : options_(options) {
  const int workers = std::max(1, options_.num_workers);
  for (int i = 0; i < workers; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

SolveBatcher::~SolveBatcher() { Shutdown(); }

void SolveBatcher::Submit(std::shared_ptr<const engine::RadiositySystem> system,
                          std::span<const float> emission, std::span<float> radiosity,
                          Clock::time_point deadline, Done done) {
  const std::size_t values = static_cast<std::size_t>(system->num_patches()) * engine::kNumChannels;
  CHECK_EQ(emission.size(), values);
  CHECK_EQ(radiosity.size(), values);
  UniqueMutexLock lock(&mu_);
  if (stopping_) {
    lock.Unlock();
    done(CancelledError("server is shutting down"), 0);
    return;
  }
  Queue& q = queues_[system.get()];
  if (!q.system) q.system = std::move(system);
  q.pending.push_back({emission, radiosity, Clock::now(), deadline, std::move(done)});
  ++stats_.pending;
  lock.Unlock();
  cv_.NotifyOne();
}

SolveBatcher::Queue* SolveBatcher::PickDue(Clock::time_point now, Clock::time_point* wake_at) {
  Queue* due = nullptr;
  for (auto& [key, q] : queues_) {
    if (q.running || q.pending.empty()) continue;
    const Clock::time_point ready_at =
        std::max(q.pending.front().enqueued, q.last_finished) + options_.window;
    const bool full = q.pending.size() >= static_cast<std::size_t>(options_.max_batch);
    if (full || ready_at <= now) {
      // Oldest first, so a busy scene cannot starve another.
      if (due == nullptr || q.pending.front().enqueued < due->pending.front().enqueued) due = &q;
    } else {
      *wake_at = std::min(*wake_at, ready_at);
    }
  }
  return due;
}

void SolveBatcher::WorkerLoop() {
  UniqueMutexLock lock(&mu_);
  for (;;) {
    if (stopping_) return;
    const Clock::time_point now = Clock::now();
    Clock::time_point wake_at = Clock::time_point::max();
    Queue* q = PickDue(now, &wake_at);
    if (q == nullptr) {
      if (wake_at == Clock::time_point::max()) {
        cv_.Wait(&mu_);
      } else {
        cv_.WaitUntil(&mu_, wake_at);
      }
      continue;
    }
    // Take the batch; expired requests leave it here.
    std::vector<Pending> batch, expired;
    while (!q->pending.empty() && batch.size() < static_cast<std::size_t>(options_.max_batch)) {
      Pending p = std::move(q->pending.front());
      q->pending.pop_front();
      (p.deadline <= now ? expired : batch).push_back(std::move(p));
    }
    stats_.pending -= batch.size() + expired.size();
    stats_.deadline_dropped += expired.size();
    std::shared_ptr<const engine::RadiositySystem> system = q->system;
    const engine::RadiositySystem* key = system.get();
    q->running = true;
    if (!batch.empty()) {
      ++stats_.batches;
      stats_.requests += batch.size();
      stats_.max_batch = std::max<uint64_t>(stats_.max_batch, batch.size());
    }
    lock.Unlock();

    for (Pending& p : expired) {
      p.done(Status(StatusCode::kDeadlineExceeded, "deadline passed before the solve started"), 0);
    }
    if (!batch.empty()) {
      std::vector<std::span<const float>> emission;
      std::vector<std::span<float>> radiosity;
      emission.reserve(batch.size());
      radiosity.reserve(batch.size());
      for (const Pending& p : batch) {
        emission.push_back(p.emission);
        radiosity.push_back(p.radiosity);
      }
      const Status status = system->SolveColumns(emission, radiosity);
      const int size = static_cast<int>(batch.size());
      for (Pending& p : batch) p.done(status, size);
    }

    lock.Lock();
    auto it = queues_.find(key);
    if (it != queues_.end()) {
      it->second.running = false;
      it->second.last_finished = Clock::now();
      // Drop idle queues so a deleted scene's system is released.
      if (it->second.pending.empty()) queues_.erase(it);
    }
    if (!queues_.empty()) cv_.NotifyOne();
  }
}

void SolveBatcher::Shutdown() {
  std::vector<Pending> cancelled;
  {
    MutexLock lock(&mu_);
    if (stopping_ && workers_.empty()) return;
    stopping_ = true;
    for (auto& [key, q] : queues_) {
      for (Pending& p : q.pending) cancelled.push_back(std::move(p));
      q.pending.clear();
    }
    stats_.pending = 0;
  }
  cv_.NotifyAll();
  for (std::thread& t : workers_) t.join();
  workers_.clear();
  for (Pending& p : cancelled) p.done(CancelledError("server is shutting down"), 0);
}

SolveBatcher::Stats SolveBatcher::stats() const {
  MutexLock lock(&mu_);
  return stats_;
}

}  // namespace relight::service
