// ParallelFor: runs fn(begin_i, end_i) over [begin, end) in chunks of `grain`
// on all hardware threads, handing chunks out dynamically (rows of a packed
// triangle differ in length, so static splits would leave a core idle).
// Blocks until every chunk is done. fn must be safe to call concurrently on
// disjoint ranges. Used for one-off passes (assembly, form factors), not for
// per-request work (threads are started per call).
//
// RunOnAllCores: per-request fan-out (the channel factors of one batched
// solve) on a persistent pool of HardwareThreads() - 1 helper threads plus
// the caller, so no thread is started per request and the helpers'
// thread_local scratch buffers stay warm.
#pragma once

#include <algorithm>
#include <atomic>
#include <functional>
#include <thread>
#include <vector>

namespace relight::engine {

inline int HardwareThreads() {
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

template <typename Fn>
void ParallelFor(int begin, int end, int grain, Fn&& fn, int num_threads = 0) {
  if (end <= begin) return;
  grain = std::max(1, grain);
  const int chunks = (end - begin + grain - 1) / grain;
  const int threads = std::min(chunks, num_threads > 0 ? num_threads : HardwareThreads());
  std::atomic<int> next{0};
  auto worker = [&] {
    for (int c = next.fetch_add(1); c < chunks; c = next.fetch_add(1)) {
      const int b = begin + c * grain;
      fn(b, std::min(end, b + grain));
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(static_cast<std::size_t>(threads - 1));
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& th : pool) th.join();
}

// Runs task(0) .. task(count - 1), each exactly once, on the calling thread
// and the persistent helper threads; returns when all have finished. Tasks
// are handed out dynamically in index order. Safe to call from many threads
// at once (their tasks share the helpers). task must not throw (catch inside
// it and report after the call), and must not call RunOnAllCores with a
// count above 1 (a count of 1 runs inline).
void RunOnAllCores(int count, const std::function<void(int)>& task);

}  // namespace relight::engine
