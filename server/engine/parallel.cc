#include "server/engine/parallel.h"

#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>

namespace relight::engine {
namespace {

// One RunOnAllCores call: its tasks are claimed through `next`; the caller
// waits until every claimed task has finished and no helper still holds it.
struct Batch {
  const std::function<void(int)>* task;
  int count;
  std::atomic<int> next{0};
  std::mutex mu;
  std::condition_variable cv;
  int finished = 0;  // tasks finished, under mu
  int holders = 0;   // helpers working on this batch, under mu

  // Claims and runs tasks until none is left; returns how many it ran.
  int Drain() {
    int ran = 0;
    for (int i = next.fetch_add(1); i < count; i = next.fetch_add(1)) {
      (*task)(i);
      ++ran;
    }
    return ran;
  }
};

class HelperPool {
 public:
  static HelperPool& Instance() {
    // Leaked on purpose: helpers must outlive every static that might use
    // them during exit.
    static HelperPool* pool = new HelperPool(HardwareThreads() - 1);
    return *pool;
  }

  void Run(int count, const std::function<void(int)>& task) {
    Batch batch;
    batch.task = &task;
    batch.count = count;
    {
      std::lock_guard<std::mutex> lock(mu_);
      for (int h = 0; h < std::min(count - 1, helpers_); ++h) queue_.push_back(&batch);
    }
    cv_.notify_all();
    const int ran = batch.Drain();
    {
      std::unique_lock<std::mutex> lock(batch.mu);
      batch.finished += ran;
      batch.cv.wait(lock, [&] { return batch.finished == count; });
    }
    {
      // Entries no helper took must not outlive the batch. (Lock order is
      // mu_ before a batch's mu, as in Loop.)
      std::lock_guard<std::mutex> qlock(mu_);
      queue_.erase(std::remove(queue_.begin(), queue_.end(), &batch), queue_.end());
    }
    // A helper that took an entry registered itself under mu_, so it is
    // counted now; wait until it has let go.
    std::unique_lock<std::mutex> lock(batch.mu);
    batch.cv.wait(lock, [&] { return batch.holders == 0; });
  }

 private:
  explicit HelperPool(int helpers) : helpers_(std::max(0, helpers)) {
    for (int h = 0; h < helpers_; ++h) std::thread([this] { Loop(); }).detach();
  }

  void Loop() {
    for (;;) {
      Batch* b = nullptr;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return !queue_.empty(); });
        b = queue_.front();
        queue_.pop_front();
        std::lock_guard<std::mutex> block(b->mu);  // registered before mu_ is released
        ++b->holders;
      }
      const int ran = b->Drain();
      std::lock_guard<std::mutex> block(b->mu);
      b->finished += ran;
      --b->holders;
      b->cv.notify_all();
    }
  }

  const int helpers_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Batch*> queue_;
};

}  // namespace

void RunOnAllCores(int count, const std::function<void(int)>& task) {
  if (count <= 0) return;
  if (count == 1) {
    task(0);
    return;
  }
  HelperPool::Instance().Run(count, task);
}

}  // namespace relight::engine
