// The floor under relight-load's groups_1 phase: gRPC alone answering one
// bidirectional stream, one message in flight, each answer a fixed payload
// of the response's size, over loopback TCP in the benchmark's process
// (docs/benchmark.md, phase echo_1). No protobuf, no relight code: what is
// left per request is gRPC core (HTTP/2 framing, flow control, its
// completion-queue threads) and the kernel's loopback.
#pragma once

#include <cstddef>
#include <vector>

namespace relight::bench {

struct EchoResult {
  std::size_t requests = 0;
  std::size_t errors = 0;
  double seconds = 0;
  std::vector<double> latency_ms;
};

// Serves a callback-API generic bidi stream (the API relightd's Relight
// stream uses) on 127.0.0.1:0 and drives it from this thread with a client
// channel whose arguments are the relight client library's, for `seconds`.
// Requests are `request_bytes` long, answers `response_bytes`.
EchoResult RunGrpcEcho(std::size_t request_bytes, std::size_t response_bytes, double seconds);

}  // namespace relight::bench
