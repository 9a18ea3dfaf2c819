// HttpServer: relightd's optional HTTP/1.1 port (Boost.Beast), off unless
// --http-listen is given. It serves
//   - gRPC-Web (application/grpc-web[+proto], application/grpc-web-text) for
//     the unary, server-streaming and client-streaming methods of
//     relight.v1.Relight (a client stream buffered: all its messages in one
//     request body, capped by max_upload_bytes), each call forwarded as raw
//     bytes with a generic stub over the RelightServer's in-process channel:
//     the same handlers, auth and limits as the gRPC port, no loopback
//     connection, no second copy of any handler;
//   - static files from `root` (GET/HEAD; none when root is empty);
//   - CORS, only for the listed origins.
// docs/web.md describes the protocol as served and its security.
//
// Threads: its own io_context, `threads` threads, one strand per connection.
// gRPC's callback threads only copy bytes and post to the strand. A client
// that goes away mid-call cancels the forwarded call (TryCancel).
//
// Shutdown() (also the destructor) stops accepting, cancels every forwarded
// call, waits for their completion and joins the threads; call it before the
// RelightServer shuts down. Thread-safe.
#pragma once

#include <grpcpp/grpcpp.h>

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "server/common/status.h"

namespace relight::web {

struct HttpOptions {
  // host:port, [v6]:port or :port / port (loopback); port 0 picks a free one.
  std::string listen_address;
  std::string root;                       // static files; "" = none
  std::vector<std::string> cors_origins;  // exact Origin values allowed
  int max_message_bytes = 64 << 20;       // per gRPC-Web message, as the gRPC port
  // The request body of a client-streamed method (UploadScene): every
  // message with its framing, as sent (base64 in text mode).
  std::size_t max_upload_bytes = std::size_t{256} << 20;
  int threads = 2;
};

class HttpServer {
 public:
  // Binds and starts serving. INVALID_ARGUMENT for a malformed address or a
  // root that is not a directory; UNAVAILABLE naming the address and reason
  // when it cannot be bound.
  static StatusOr<std::unique_ptr<HttpServer>> Create(const HttpOptions& options,
                                                      std::shared_ptr<grpc::Channel> channel);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  int port() const;
  void Shutdown();

  class Impl;

 private:
  explicit HttpServer(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

// The host part of an --http-listen value, for the loopback check: "" -> the
// default host. NormalizeHttpListen("8080") == "127.0.0.1:8080",
// (":8080") == "127.0.0.1:8080", others unchanged.
std::string NormalizeHttpListen(const std::string& address);

}  // namespace relight::web
