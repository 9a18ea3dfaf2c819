#include "server/common/mutex.h"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

namespace relight {
namespace {

TEST(MutexTest, TryLockFailsWhileAnotherThreadHoldsIt) {
  Mutex mu;
  MutexLock lock(&mu);
  bool got = false;
  std::thread([&] {
    if (mu.TryLock()) {
      got = true;
      mu.Unlock();
    }
  }).join();
  EXPECT_FALSE(got);
}

TEST(MutexTest, UniqueMutexLockUnlockLetsAnotherThreadIn) {
  Mutex mu;
  int value = 0;
  {
    UniqueMutexLock lock(&mu);
    lock.Unlock();
    std::thread([&] {
      MutexLock inner(&mu);
      value = 1;
    }).join();
    lock.Lock();
    EXPECT_EQ(value, 1);
  }
  // The destructor released the relocked mutex.
  bool free = false;
  if (mu.TryLock()) {
    free = true;
    mu.Unlock();
  }
  EXPECT_TRUE(free);
}

struct Flag {
  Mutex mu;
  CondVar cv;
  bool set GUARDED_BY(mu) = false;
};

TEST(CondVarTest, WaitReturnsAfterNotifyWithTheMutexHeld) {
  Flag f;
  std::thread setter([&] {
    MutexLock lock(&f.mu);
    f.set = true;
    f.cv.NotifyAll();
  });
  {
    MutexLock lock(&f.mu);
    while (!f.set) f.cv.Wait(&f.mu);
    EXPECT_TRUE(f.set);
  }
  setter.join();
}

TEST(CondVarTest, WaitUntilTimesOutWithTheMutexHeld) {
  Flag f;
  MutexLock lock(&f.mu);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(20);
  std::cv_status status = std::cv_status::no_timeout;
  while (!f.set && status == std::cv_status::no_timeout) status = f.cv.WaitUntil(&f.mu, deadline);
  EXPECT_EQ(status, std::cv_status::timeout);
  EXPECT_GE(std::chrono::steady_clock::now(), deadline);
  EXPECT_FALSE(f.set);
}

}  // namespace
}  // namespace relight
