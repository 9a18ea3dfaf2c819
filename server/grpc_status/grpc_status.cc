#include "server/grpc_status/grpc_status.h"

namespace relight {

std::string WireSafeMessage(std::string_view m) {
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

grpc::Status ToGrpcStatus(const Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), WireSafeMessage(s.message()));
}

Status FromGrpcStatus(const grpc::Status& s) {
  if (s.ok()) return OkStatus();
  return Status(static_cast<StatusCode>(s.error_code()), s.error_message());
}

}  // namespace relight
