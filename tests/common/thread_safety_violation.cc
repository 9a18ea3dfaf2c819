// Deliberately wrong: touches a GUARDED_BY member and calls a REQUIRES
// function without the lock. Its target is EXCLUDE_FROM_ALL, so the normal
// build never compiles it; the ctest common_thread_safety_analysis_is_live
// builds it with the project's warning flags and passes only if clang rejects
// it with both diagnostics below. If
// that test fails, -Wthread-safety has dropped out of relight_warnings (or the
// annotations in server/common/ stopped expanding), and the GUARDED_BY
// annotations across the tree are no longer being checked.
#include "server/common/mutex.h"

namespace relight {

class Counter {
 public:
  void AddLocked() {
    MutexLock lock(&mu_);
    BumpLocked();  // fine: mu_ held
  }
  void AddUnlocked() {
    ++count_;      // expected: writing variable 'count_' requires holding mutex 'mu_'
    BumpLocked();  // expected: calling function 'BumpLocked' requires holding mutex 'mu_'
  }

 private:
  void BumpLocked() REQUIRES(mu_) { ++count_; }

  Mutex mu_;
  int count_ GUARDED_BY(mu_) = 0;
};

void Use() {
  Counter c;
  c.AddLocked();
  c.AddUnlocked();
}

}  // namespace relight
