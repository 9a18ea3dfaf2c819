// relight::Status and relight::StatusOr<T>: the error model of every relight
// library below the gRPC layer.
//
// Expected failures (bad input, a full disk, a cancelled job) are returned as
// a Status, never thrown. The codes mirror absl/gRPC canonical codes so the
// service converts them to grpc::Status in one place without a lookup table.
// A Status is a small value type (code + message); copying is cheap and it is
// safe to pass between threads. StatusOr<T> holds either a T or a non-OK
// Status; reading the value of a non-OK StatusOr is a programmer error and
// aborts with the status printed.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

namespace relight {

// Numeric values match grpc::StatusCode and absl::StatusCode.
enum class StatusCode : int {
  kOk = 0,
  kCancelled = 1,
  kUnknown = 2,
  kInvalidArgument = 3,
  kDeadlineExceeded = 4,
  kNotFound = 5,
  kAlreadyExists = 6,
  kPermissionDenied = 7,
  kResourceExhausted = 8,
  kFailedPrecondition = 9,
  kAborted = 10,
  kOutOfRange = 11,
  kUnimplemented = 12,
  kInternal = 13,
  kUnavailable = 14,
  kDataLoss = 15,
  kUnauthenticated = 16,
};

// "INVALID_ARGUMENT", "DATA_LOSS", ...: the canonical upper-case names.
std::string_view StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK
  Status(StatusCode code, std::string message);

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

  // "OK" or "INVALID_ARGUMENT: patch 12: reflectance 1.2 is not in [0, 1)".
  std::string ToString() const;

  // Returns a copy whose message is "<prefix>: <message>"; OK stays OK.
  Status WithContext(std::string_view prefix) const;

  friend bool operator==(const Status&, const Status&) = default;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status OkStatus() { return Status(); }
Status InvalidArgumentError(std::string message);
Status NotFoundError(std::string message);
Status FailedPreconditionError(std::string message);
Status ResourceExhaustedError(std::string message);
Status CancelledError(std::string message);
Status InternalError(std::string message);
Status DataLossError(std::string message);
Status UnavailableError(std::string message);
Status AlreadyExistsError(std::string message);
Status OutOfRangeError(std::string message);
Status AbortedError(std::string message);

namespace internal {
[[noreturn]] void DieOnBadStatusAccess(const Status& status);
}  // namespace internal

template <typename T>
class [[nodiscard]] StatusOr {
 public:
  // REQUIRES: !status.ok(). An OK status without a value is a programmer
  // error; it is turned into INTERNAL so the failure is never silent.
  StatusOr(Status status) : status_(std::move(status)) {  // NOLINT: implicit by design
    if (status_.ok())
      status_ = InternalError("StatusOr constructed from OK status without a value");
  }
  StatusOr(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }

  T& value() & {
    if (!ok()) internal::DieOnBadStatusAccess(status_);
    return *value_;
  }
  const T& value() const& {
    if (!ok()) internal::DieOnBadStatusAccess(status_);
    return *value_;
  }
  T&& value() && {
    if (!ok()) internal::DieOnBadStatusAccess(status_);
    return std::move(*value_);
  }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace relight

// Evaluates `expr` (a Status); returns it from the enclosing function if not OK.
#define RELIGHT_RETURN_IF_ERROR(expr)                  \
  do {                                                 \
    ::relight::Status relight_status_ = (expr);        \
    if (!relight_status_.ok()) return relight_status_; \
  } while (0)

#define RELIGHT_STATUS_CONCAT_INNER(a, b) a##b
#define RELIGHT_STATUS_CONCAT(a, b) RELIGHT_STATUS_CONCAT_INNER(a, b)

// RELIGHT_ASSIGN_OR_RETURN(auto x, MakeX()); declares x from a StatusOr, or
// returns its error from the enclosing function.
#define RELIGHT_ASSIGN_OR_RETURN(lhs, expr) \
  RELIGHT_ASSIGN_OR_RETURN_IMPL(RELIGHT_STATUS_CONCAT(relight_statusor_, __LINE__), lhs, expr)
#define RELIGHT_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                  \
  if (!tmp.ok()) return tmp.status();                 \
  lhs = std::move(tmp).value()
