#include "server/engine/parallel.h"

#include <deque>
#include <memory>

#include "server/common/mutex.h"

namespace relight::engine {
namespace {

// One RunOnAllCores call: its tasks are claimed through `next`; the caller
// waits until every claimed task has finished and no helper still holds it.
struct Batch {
  const std::function<void(int)>* task;
  int count;
  std::atomic<int> next{0};
  Mutex mu;
  CondVar cv;
  int finished GUARDED_BY(mu) = 0;  // tasks finished
  int holders GUARDED_BY(mu) = 0;   // helpers working on this batch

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

  void Run(int count, const std::function<void(int)>& task) EXCLUDES(mu_) {
    Batch batch;
    batch.task = &task;
    batch.count = count;
    {
      MutexLock lock(&mu_);
      for (int h = 0; h < std::min(count - 1, helpers_); ++h) queue_.push_back(&batch);
    }
    cv_.NotifyAll();
    const int ran = batch.Drain();
    {
      MutexLock lock(&batch.mu);
      batch.finished += ran;
      while (batch.finished != count) batch.cv.Wait(&batch.mu);
    }
    {
      // Entries no helper took must not outlive the batch. (Lock order is
      // mu_ before a batch's mu, as in Loop.)
      MutexLock qlock(&mu_);
      queue_.erase(std::remove(queue_.begin(), queue_.end(), &batch), queue_.end());
    }
    // A helper that took an entry registered itself under mu_, so it is
    // counted now; wait until it has let go.
    MutexLock lock(&batch.mu);
    while (batch.holders != 0) batch.cv.Wait(&batch.mu);
  }

 private:
  explicit HelperPool(int helpers) : helpers_(std::max(0, helpers)) {
    for (int h = 0; h < helpers_; ++h) std::thread([this] { Loop(); }).detach();
  }

  void Loop() EXCLUDES(mu_) {
    for (;;) {
      Batch* b = nullptr;
      {
        MutexLock lock(&mu_);
        while (queue_.empty()) cv_.Wait(&mu_);
        b = queue_.front();
        queue_.pop_front();
        MutexLock block(&b->mu);  // registered before mu_ is released
        ++b->holders;
      }
      const int ran = b->Drain();
      MutexLock block(&b->mu);
      b->finished += ran;
      --b->holders;
      b->cv.NotifyAll();
    }
  }

  const int helpers_;
  Mutex mu_;  // acquired before any batch's mu
  CondVar cv_;
  std::deque<Batch*> queue_ GUARDED_BY(mu_);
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
