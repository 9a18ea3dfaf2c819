// CHECK macros: invariants that only a programmer error can break.
//
// A failed CHECK prints where it failed, the condition, and for the
// comparison forms both operands' values, then aborts:
//   relight: CHECK failed at server/service/solve_batcher.cc:71:
//   emission.size() == stride (12 vs 24000)
// They are for preconditions a caller has already guaranteed (the service
// validates every request before the engine sees it) and for internal
// consistency. Bad user input is never CHECKed: it is a Status back to the
// caller (status.h). CHECKs stay on in release builds: each is a comparison
// on a path that already does O(n) work, and a silent wrong answer is worse
// than a crash with both values printed.
//
// Values are printed with their ToString() when they have one, else with
// operator<<, else as "(unprintable)". Operands are evaluated exactly once.
// Thread-safe (one write to stderr, then abort).
#pragma once

#include <concepts>
#include <ostream>
#include <sstream>
#include <string>

namespace relight::internal {

[[noreturn]] void CheckFailed(const char* file, int line, const char* condition,
                              const std::string& values);

template <typename T>
std::string CheckValueString(const T& v) {
  if constexpr (requires {
                  { v.ToString() } -> std::convertible_to<std::string>;
                }) {
    return v.ToString();
  } else if constexpr (requires(std::ostream & os) { os << v; }) {
    std::ostringstream out;
    out.precision(9);
    out << v;
    return out.str();
  } else {
    return "(unprintable)";
  }
}

template <typename A, typename B, typename Op>
inline void CheckOp(const A& a, const B& b, Op op, const char* file, int line,
                    const char* condition) {
  if (!op(a, b)) [[unlikely]] {
    CheckFailed(file, line, condition, CheckValueString(a) + " vs " + CheckValueString(b));
  }
}

}  // namespace relight::internal

#define RELIGHT_CHECK_OP_(a, b, op)                                                           \
  ::relight::internal::CheckOp((a), (b), [](const auto& x, const auto& y) { return x op y; }, \
                               __FILE__, __LINE__, #a " " #op " " #b)

#define CHECK(condition)                                                               \
  do {                                                                                 \
    if (!(condition)) [[unlikely]] {                                                   \
      ::relight::internal::CheckFailed(__FILE__, __LINE__, #condition, std::string()); \
    }                                                                                  \
  } while (0)
#define CHECK_EQ(a, b) RELIGHT_CHECK_OP_(a, b, ==)
#define CHECK_NE(a, b) RELIGHT_CHECK_OP_(a, b, !=)
#define CHECK_LT(a, b) RELIGHT_CHECK_OP_(a, b, <)
#define CHECK_LE(a, b) RELIGHT_CHECK_OP_(a, b, <=)
#define CHECK_GT(a, b) RELIGHT_CHECK_OP_(a, b, >)
#define CHECK_GE(a, b) RELIGHT_CHECK_OP_(a, b, >=)
