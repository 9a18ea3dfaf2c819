// The one place where relight::Status becomes grpc::Status (and back, for the
// client library). Codes are numbered alike, so the mapping is a cast.
#pragma once

#include <grpcpp/support/status.h>

#include "server/common/status.h"

namespace relight::service {

inline grpc::Status ToGrpcStatus(const Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), s.message());
}

inline Status FromGrpcStatus(const grpc::Status& s) {
  if (s.ok()) return OkStatus();
  return Status(static_cast<StatusCode>(s.error_code()), s.error_message());
}

}  // namespace relight::service
