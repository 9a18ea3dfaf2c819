// Mutex, its RAII locks, and a condition variable, annotated for clang's
// thread-safety analysis (thread_annotations.h). Production code locks
// through these rather than std::mutex, so that GUARDED_BY and REQUIRES are
// checked by CI's clang build.
//
//   Mutex            std::mutex with annotated Lock/Unlock. Not reentrant.
//   MutexLock        holds a Mutex for its scope (std::lock_guard).
//   UniqueMutexLock  the same, but may Unlock() and Lock() again mid-scope
//                    (std::unique_lock without deferred/adopted construction).
//   CondVar          std::condition_variable that waits on a held Mutex.
//
// Thread-safety: Mutex and CondVar are thread-safe; a MutexLock or
// UniqueMutexLock belongs to the thread that made it. None of them is
// copyable or movable. A lock refers to its Mutex, which must outlive it.
//
// Waiting: the analysis checks a lambda as a function of its own with no
// lock held, so a predicate passed to a wait could not read guarded members.
// Write waits as loops instead, with the Mutex held:
//   MutexLock lock(&mu_);
//   while (queue_.empty()) cv_.Wait(&mu_);
// For the same reason a callback that its caller runs under the lock starts
// with mu_.AssertHeld() if it touches guarded members.
//
// From the std types:
//   std::mutex mu_;                         Mutex mu_;
//   std::lock_guard<std::mutex> l(mu_);     MutexLock l(&mu_);
//   std::unique_lock<std::mutex> l(mu_);    UniqueMutexLock l(&mu_);
//   l.unlock(); ... l.lock();               l.Unlock(); ... l.Lock();
//   std::condition_variable cv_;            CondVar cv_;
//   cv_.wait(l) / cv_.wait_until(l, t)      cv_.Wait(&mu_) / cv_.WaitUntil(&mu_, t)
//   cv_.wait(l, [&] { return ready_; })     while (!ready_) cv_.Wait(&mu_);
//   cv_.notify_one() / notify_all()         cv_.NotifyOne() / NotifyAll()
#pragma once

#include <chrono>
#include <condition_variable>
#include <mutex>

#include "server/common/thread_annotations.h"

namespace relight {

class CAPABILITY("mutex") Mutex {
 public:
  Mutex() = default;
  Mutex(const Mutex&) = delete;
  Mutex& operator=(const Mutex&) = delete;

  void Lock() ACQUIRE() { mu_.lock(); }
  void Unlock() RELEASE() { mu_.unlock(); }
  // True (and held) if the mutex was free; never blocks.
  bool TryLock() TRY_ACQUIRE(true) { return mu_.try_lock(); }

  // Tells the analysis that the calling thread holds the mutex, for code it
  // cannot follow (a callback that its caller runs under the lock). Not
  // checked at run time: std::mutex does not know its owner.
  void AssertHeld() const ASSERT_CAPABILITY(this) {}

 private:
  friend class CondVar;
  std::mutex mu_;
};

class SCOPED_CAPABILITY MutexLock {
 public:
  explicit MutexLock(Mutex* mu) ACQUIRE(mu) : mu_(mu) { mu_->Lock(); }
  ~MutexLock() RELEASE() { mu_->Unlock(); }
  MutexLock(const MutexLock&) = delete;
  MutexLock& operator=(const MutexLock&) = delete;

 private:
  Mutex* const mu_;
};

class SCOPED_CAPABILITY UniqueMutexLock {
 public:
  explicit UniqueMutexLock(Mutex* mu) ACQUIRE(mu) : mu_(mu) { mu_->Lock(); }
  ~UniqueMutexLock() RELEASE() {
    if (held_) mu_->Unlock();
  }
  UniqueMutexLock(const UniqueMutexLock&) = delete;
  UniqueMutexLock& operator=(const UniqueMutexLock&) = delete;

  // REQUIRES: held (the analysis checks this).
  void Unlock() RELEASE() {
    held_ = false;
    mu_->Unlock();
  }
  // REQUIRES: not held (the analysis checks this).
  void Lock() ACQUIRE() {
    mu_->Lock();
    held_ = true;
  }

 private:
  Mutex* const mu_;
  bool held_ = true;
};

class CondVar {
 public:
  CondVar() = default;
  CondVar(const CondVar&) = delete;
  CondVar& operator=(const CondVar&) = delete;

  // Releases *mu, blocks until notified (or spuriously woken), and takes *mu
  // again before returning. Callers loop on their condition.
  void Wait(Mutex* mu) REQUIRES(mu) {
    std::unique_lock<std::mutex> lock(mu->mu_, std::adopt_lock);
    cv_.wait(lock);
    lock.release();  // still held: the caller's lock owns it
  }

  // As Wait, but also returns at `deadline`: std::cv_status::timeout if it
  // passed, else no_timeout. *mu is held again either way.
  template <typename Clock, typename Duration>
  std::cv_status WaitUntil(Mutex* mu, const std::chrono::time_point<Clock, Duration>& deadline)
      REQUIRES(mu) {
    std::unique_lock<std::mutex> lock(mu->mu_, std::adopt_lock);
    const std::cv_status status = cv_.wait_until(lock, deadline);
    lock.release();
    return status;
  }

  void NotifyOne() { cv_.notify_one(); }
  void NotifyAll() { cv_.notify_all(); }

 private:
  std::condition_variable cv_;
};

}  // namespace relight
