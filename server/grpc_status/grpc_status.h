// The one place where relight::Status becomes grpc::Status, and back. Both
// sides of the wire link this library (relight_grpc_status): the service to
// answer, the client library to report what it was answered. Codes are
// numbered alike (server/common/status.h), so the mapping is a cast.
//
// Thread-safe: pure functions.
#pragma once

#include <grpcpp/support/status.h>

#include <cstddef>
#include <string>
#include <string_view>

#include "server/common/status.h"

namespace relight {

// A status message travels in HTTP/2 metadata, percent-encoded (3 bytes for
// a byte outside printable ASCII), and a client refuses metadata above its
// limit (8 KiB by default) as RESOURCE_EXHAUSTED: a message echoing a huge
// client-supplied id or name would replace the real code. So messages are
// cut to this many encoded bytes.
inline constexpr std::size_t kMaxStatusMessageWireBytes = 6000;

// `m` if its encoded size is within kMaxStatusMessageWireBytes; otherwise its
// longest prefix that is (cut at a UTF-8 character boundary), followed by
// "... (N more bytes cut)".
std::string WireSafeMessage(std::string_view m);

// OK -> grpc::Status::OK; otherwise the same code with WireSafeMessage of
// the message.
grpc::Status ToGrpcStatus(const Status& s);

// The reverse, for a status a client received.
Status FromGrpcStatus(const grpc::Status& s);

}  // namespace relight
