// The one place where relight::Status becomes grpc::Status (and back, for the
// client library). Codes are numbered alike, so the mapping is a cast.
#pragma once

#include <grpcpp/support/status.h>

#include <string>
#include <string_view>

#include "server/common/status.h"

namespace relight::service {

// A status message travels in HTTP/2 metadata, percent-encoded (3 bytes for
// a byte outside printable ASCII), and a client refuses metadata above its
// limit (8 KiB by default) as RESOURCE_EXHAUSTED: a message echoing a huge
// client-supplied id or name would replace the real code. So messages are
// cut to this many encoded bytes.
inline constexpr std::size_t kMaxStatusMessageWireBytes = 6000;

inline std::string WireSafeMessage(std::string_view m) {
  std::size_t wire = 0, keep = 0;
  for (; keep < m.size(); ++keep) {
    const auto c = static_cast<unsigned char>(m[keep]);
    wire += (c >= 0x20 && c < 0x7f && c != '%') ? 1 : 3;
    if (wire > kMaxStatusMessageWireBytes) break;
  }
  if (keep == m.size()) return std::string(m);
  while (keep > 0 && (static_cast<unsigned char>(m[keep]) & 0xC0) == 0x80) --keep;  // whole UTF-8
  return std::string(m.substr(0, keep)) + "... (" + std::to_string(m.size() - keep) +
         " more bytes cut)";
}

inline grpc::Status ToGrpcStatus(const Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), WireSafeMessage(s.message()));
}

inline Status FromGrpcStatus(const grpc::Status& s) {
  if (s.ok()) return OkStatus();
  return Status(static_cast<StatusCode>(s.error_code()), s.error_message());
}

}  // namespace relight::service
