// Clang thread-safety annotations: attributes that let clang check, at
// compile time, that a member is only touched with its mutex held and that a
// function's lock preconditions hold at every call.
//
// With clang and -Wthread-safety (CI's clang build has it, as an error) a
// violation is a compile error; with GCC, which has no such analysis, every
// macro expands to nothing. The analysis only understands annotated types:
// lock through relight::Mutex and its RAII locks (server/common/mutex.h), not
// std::mutex, which libstdc++ does not annotate.
//
//   class Counter {
//    public:
//     void Add(int n) EXCLUDES(mu_) { MutexLock lock(&mu_); total_ += n; }
//    private:
//     void AddLocked(int n) REQUIRES(mu_) { total_ += n; }
//     Mutex mu_;
//     int total_ GUARDED_BY(mu_) = 0;
//   };
//
// Lambdas are analysed as functions of their own, with no lock held: a
// predicate that reads guarded members cannot be checked inside a lambda, so
// write condition-variable waits as loops (see CondVar in mutex.h).
//
// gRPC's headers pull in absl/base/internal/thread_annotations.h, which
// defines GUARDED_BY, PT_GUARDED_BY, ACQUIRED_AFTER, ACQUIRED_BEFORE and
// NO_THREAD_SAFETY_ANALYSIS as the same clang attributes. Those five are
// defined here only if absl has not defined them yet; when absl comes second,
// its redefinition is in a system header, where clang does not warn.
//
// Reference: https://clang.llvm.org/docs/ThreadSafetyAnalysis.html
#pragma once

#if defined(__clang__)
#define RELIGHT_THREAD_ANNOTATION(x) __attribute__((x))
#else
#define RELIGHT_THREAD_ANNOTATION(x)
#endif

// A type that is a lock (a mutex). The name appears in diagnostics.
#define CAPABILITY(x) RELIGHT_THREAD_ANNOTATION(capability(x))

// An RAII type that holds a capability for its lifetime (MutexLock).
#define SCOPED_CAPABILITY RELIGHT_THREAD_ANNOTATION(scoped_lockable)

// A data member that may only be read or written with `x` held.
#ifndef GUARDED_BY
#define GUARDED_BY(x) RELIGHT_THREAD_ANNOTATION(guarded_by(x))
#endif

// A pointer member whose pointee may only be touched with `x` held (the
// pointer itself is not guarded).
#ifndef PT_GUARDED_BY
#define PT_GUARDED_BY(x) RELIGHT_THREAD_ANNOTATION(pt_guarded_by(x))
#endif

// Lock order: this mutex is acquired after / before the listed ones.
// (Checked only with -Wthread-safety-beta; recorded here for readers.)
#ifndef ACQUIRED_AFTER
#define ACQUIRED_AFTER(...) RELIGHT_THREAD_ANNOTATION(acquired_after(__VA_ARGS__))
#endif
#ifndef ACQUIRED_BEFORE
#define ACQUIRED_BEFORE(...) RELIGHT_THREAD_ANNOTATION(acquired_before(__VA_ARGS__))
#endif

// The caller must hold the capabilities (exclusively / shared) on entry; they
// are still held on return. Replaces the comment "REQUIRES: mu_ held".
#define REQUIRES(...) RELIGHT_THREAD_ANNOTATION(requires_capability(__VA_ARGS__))
#define REQUIRES_SHARED(...) RELIGHT_THREAD_ANNOTATION(requires_shared_capability(__VA_ARGS__))

// The function acquires / releases the capabilities (the caller must not /
// must hold them on entry). With no argument on a member of a CAPABILITY or
// SCOPED_CAPABILITY type, the capability is the object itself.
#define ACQUIRE(...) RELIGHT_THREAD_ANNOTATION(acquire_capability(__VA_ARGS__))
#define ACQUIRE_SHARED(...) RELIGHT_THREAD_ANNOTATION(acquire_shared_capability(__VA_ARGS__))
#define RELEASE(...) RELIGHT_THREAD_ANNOTATION(release_capability(__VA_ARGS__))
#define RELEASE_SHARED(...) RELIGHT_THREAD_ANNOTATION(release_shared_capability(__VA_ARGS__))

// The function acquires the capability only when it returns `result` (the
// first argument), e.g. TRY_ACQUIRE(true) on a TryLock.
#define TRY_ACQUIRE(...) RELIGHT_THREAD_ANNOTATION(try_acquire_capability(__VA_ARGS__))

// The caller must not hold the capabilities: the function takes them itself
// (non-reentrant mutexes deadlock otherwise).
#define EXCLUDES(...) RELIGHT_THREAD_ANNOTATION(locks_excluded(__VA_ARGS__))

// The function asserts (to the analysis) that the capability is held.
#define ASSERT_CAPABILITY(x) RELIGHT_THREAD_ANNOTATION(assert_capability(x))

// The function returns a reference to the capability `x` (an accessor).
#define RETURN_CAPABILITY(x) RELIGHT_THREAD_ANNOTATION(lock_returned(x))

// Turns the analysis off for one function. For code whose locking the
// analysis cannot follow; say why next to each use.
#ifndef NO_THREAD_SAFETY_ANALYSIS
#define NO_THREAD_SAFETY_ANALYSIS RELIGHT_THREAD_ANNOTATION(no_thread_safety_analysis)
#endif
