#include "server/web/http_server.h"

// clang-format off
#include <utility>  // before Boost.Asio (Boost 1.74 + g++ 12, C++20)

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
// clang-format on

#include <google/protobuf/descriptor.h>
#include <grpcpp/generic/generic_stub.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <thread>

#include "relight/v1/relight.pb.h"
#include "server/common/log.h"
#include "server/common/mutex.h"
#include "server/web/grpc_web.h"

namespace relight::web {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
namespace fs = std::filesystem;
using tcp = net::ip::tcp;

constexpr auto kRequestTimeout = std::chrono::seconds(60);  // reading a request / idle keep-alive
constexpr std::size_t kMaxPipelinedBytes = 64 << 10;        // read ahead while streaming
constexpr const char* kService = "/relight.v1.Relight/";

enum class MethodKind { kUnary, kServerStreaming, kClientStreaming, kBidi };

std::string_view SV(beast::string_view s) { return {s.data(), s.size()}; }

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// Request headers that are HTTP's or the browser's, never the service's.
bool ForwardableHeader(const std::string& name) {
  static const std::set<std::string> kHttp = {"host",
                                              "connection",
                                              "keep-alive",
                                              "proxy-connection",
                                              "transfer-encoding",
                                              "te",
                                              "upgrade",
                                              "expect",
                                              "content-type",
                                              "content-length",
                                              "accept",
                                              "accept-encoding",
                                              "accept-language",
                                              "user-agent",
                                              "origin",
                                              "referer",
                                              "cookie",
                                              "x-grpc-web",
                                              "x-user-agent",
                                              "pragma",
                                              "cache-control",
                                              "dnt",
                                              "priority",
                                              "authority",
                                              "proxy-authorization"};
  if (name.empty() || kHttp.count(name) > 0) return false;
  if (name.rfind("grpc-", 0) == 0 || name.rfind("sec-", 0) == 0 ||
      name.rfind("access-control-", 0) == 0) {
    return false;
  }
  if (name.size() > 4 && name.compare(name.size() - 4, 4, "-bin") == 0) return false;
  for (const char c : name) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' || c == '_' || c == '.')) {
      return false;
    }
  }
  return true;
}

bool PrintableAscii(std::string_view v) {
  for (const char c : v) {
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) > 0x7e) return false;
  }
  return true;
}

std::string ContentTypeFor(const fs::path& file) {
  static const std::map<std::string, std::string> kTypes = {
      {".html", "text/html; charset=utf-8"},
      {".htm", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".json", "application/json"},
      {".map", "application/json"},
      {".txt", "text/plain; charset=utf-8"},
      {".svg", "image/svg+xml"},
      {".png", "image/png"},
      {".jpg", "image/jpeg"},
      {".jpeg", "image/jpeg"},
      {".ico", "image/x-icon"},
      {".wasm", "application/wasm"},
      {".woff2", "font/woff2"},
  };
  const auto it = kTypes.find(Lower(file.extension().string()));
  return it == kTypes.end() ? "application/octet-stream" : it->second;
}

std::optional<std::string> UrlDecode(std::string_view s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '%') {
      out.push_back(s[i]);
      continue;
    }
    if (i + 2 >= s.size() || !std::isxdigit(static_cast<unsigned char>(s[i + 1])) ||
        !std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      return std::nullopt;
    }
    out.push_back(static_cast<char>(std::stoi(std::string(s.substr(i + 1, 2)), nullptr, 16)));
    i += 2;
  }
  return out;
}

// The file under `root` (canonical) that `target` names, or nullopt: no ".."
// segment, no NUL or backslash, and the resolved file (symlinks followed) a
// regular file inside root. A directory means its index.html.
std::optional<fs::path> ResolveStatic(const fs::path& root, std::string_view target) {
  const auto path = UrlDecode(target.substr(0, target.find_first_of("?#")));
  if (!path || path->empty() || (*path)[0] != '/') return std::nullopt;
  if (path->find('\0') != std::string::npos || path->find('\\') != std::string::npos) {
    return std::nullopt;
  }
  fs::path rel;
  std::size_t at = 1;
  while (at <= path->size()) {
    const std::size_t end = std::min(path->find('/', at), path->size());
    const std::string segment = path->substr(at, end - at);
    if (segment == "..") return std::nullopt;
    if (!segment.empty() && segment != ".") rel /= segment;
    at = end + 1;
  }
  fs::path full = root / rel;
  std::error_code ec;
  if (fs::is_directory(full, ec)) full /= "index.html";
  const fs::path canon = fs::canonical(full, ec);
  if (ec || !fs::is_regular_file(canon, ec)) return std::nullopt;
  const auto [r, c] = std::mismatch(root.begin(), root.end(), canon.begin(), canon.end());
  if (r != root.end()) return std::nullopt;
  return canon;
}

}  // namespace

class Session;

// One forwarded call: the request messages written in order, one at a time
// (the next from OnWriteDone), the last with WritesDone; every response
// message handed to the session, which asks for the next one only when it is
// written (so a slow browser slows the call, not memory). A hold keeps OnDone
// from running while the session has the turn.
class ForwardedCall final : public grpc::ClientBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  ForwardedCall(HttpServer::Impl* server, std::shared_ptr<Session> session, std::string method)
      : server_(server), session_(std::move(session)), method_(std::move(method)) {}

  grpc::ClientContext* context() { return &context_; }
  const std::string& method() const { return method_; }

  // Starts the call; `self` keeps this alive until OnDone. `body` holds the
  // request messages, `messages` their (offset, size) in it, in order; none
  // at all is an empty request stream (WritesDone alone).
  void Start(grpc::GenericStub* stub, std::shared_ptr<ForwardedCall> self, std::string body,
             std::vector<std::pair<std::size_t, std::size_t>> messages);
  // From the session, once per delivered message: the next one, or the end.
  void Next() { StartRead(&response_); }
  void Abandon() {
    context_.TryCancel();
    RemoveHold();
  }
  void Cancel() { context_.TryCancel(); }

  void OnWriteDone(bool ok) override;
  void OnReadDone(bool ok) override;
  void OnDone(const grpc::Status& status) override;

 private:
  void WriteNext();

  HttpServer::Impl* const server_;
  std::shared_ptr<Session> session_;
  const std::string method_;
  grpc::ClientContext context_;
  // The request; written messages_[0, next_), one write in flight at a time
  // (Start, then each OnWriteDone), so no lock. Freed after the last write.
  std::string body_;
  std::vector<std::pair<std::size_t, std::size_t>> messages_;
  std::size_t next_ = 0;
  grpc::ByteBuffer request_, response_;
  std::shared_ptr<ForwardedCall> self_;
};

class HttpServer::Impl {
 public:
  HttpOptions options;
  fs::path root;  // canonical; empty: no static files
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<grpc::GenericStub> stub;
  std::map<std::string, MethodKind> methods;  // "/relight.v1.Relight/X" -> kind
  net::io_context ioc;
  tcp::acceptor acceptor{ioc};
  std::vector<std::thread> threads;
  int port = 0;

  Mutex mu;
  CondVar cv;
  // Started, OnDone not yet run. Weak: Shutdown cancels those still alive.
  std::map<ForwardedCall*, std::weak_ptr<ForwardedCall>> calls GUARDED_BY(mu);
  bool shut_down GUARDED_BY(mu) = false;

  void Accept();
  // False once shutting down (the call must not start).
  bool Register(const std::shared_ptr<ForwardedCall>& call) EXCLUDES(mu) {
    MutexLock lock(&mu);
    if (shut_down) return false;
    calls.emplace(call.get(), call);
    return true;
  }
  void Unregister(ForwardedCall* call) EXCLUDES(mu) {
    MutexLock lock(&mu);
    calls.erase(call);
    cv.NotifyAll();
  }
  // The method a request target names ("/relight.v1.Relight/X?..."), or null.
  const MethodKind* Method(std::string_view target) const {
    const auto it = methods.find(std::string(target.substr(0, target.find('?'))));
    return it == methods.end() ? nullptr : &it->second;
  }
  // The request body cap for every request but a client-streamed method's:
  // one message, base64 in text mode, plus slack for framing.
  std::size_t body_limit() const {
    return (static_cast<std::size_t>(options.max_message_bytes) + kFrameHeaderBytes) / 3 * 4 + 4096;
  }
  // A client-streamed method's (an upload's): all its messages in one body.
  std::size_t upload_limit() const { return options.max_upload_bytes; }
};

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(HttpServer::Impl* server, tcp::socket socket)
      : server_(server), stream_(std::move(socket)) {}

  void Run() {
    net::post(stream_.get_executor(), [self = shared_from_this()] { self->ReadRequest(); });
  }

  // From ForwardedCall (any thread): posted to this session's strand.
  void PostMessage(std::string bytes) {
    net::post(stream_.get_executor(), [self = shared_from_this(), b = std::move(bytes)]() mutable {
      self->OnCallMessage(std::move(b));
    });
  }
  void PostDone(int code, std::string message) {
    net::post(stream_.get_executor(), [self = shared_from_this(), code, m = std::move(message)] {
      self->OnCallDone(code, m);
    });
  }

 private:
  // A request is read in two steps: the header, then, with the body cap
  // chosen for its target (OnHeader), the body.
  void ReadRequest() {
    parser_.emplace();
    parser_->header_limit(16 << 10);
    // Until the target is known, the largest cap of any: the parser checks a
    // Content-Length against it while still reading the header.
    parser_->body_limit(std::max(server_->body_limit(), server_->upload_limit()));
    upload_ = false;
    stream_.expires_after(kRequestTimeout);
    http::async_read_header(
        stream_, buffer_, *parser_,
        [self = shared_from_this()](beast::error_code ec, std::size_t) { self->OnHeader(ec); });
  }

  void OnHeader(beast::error_code ec) {
    if (ec && ec != http::error::body_limit) return Close();
    // A POST to a client-streamed method is an upload, capped on its own.
    const auto& req = parser_->get();
    const MethodKind* kind = server_->Method(SV(req.target()));
    upload_ = req.method() == http::verb::post && kind != nullptr &&
              *kind == MethodKind::kClientStreaming;
    if (ec) return BodyTooLarge();  // the Content-Length is over every cap
    // The parser checked a declared Content-Length against the largest cap
    // with the header (and counts a chunked body against body_limit as it
    // arrives): against this request's cap it is checked here.
    const auto declared = parser_->content_length();
    if (declared && *declared > body_limit()) return BodyTooLarge();
    parser_->body_limit(body_limit());
    parser_->eager(true);
    ReadBody();
  }

  std::size_t body_limit() const {
    return upload_ ? server_->upload_limit() : server_->body_limit();
  }

  // Reads the body up to the cap (the parser stops at it: nothing over it is
  // buffered). An upload's body may take as long as it keeps arriving
  // (kRequestTimeout from each read); any other request has kRequestTimeout
  // in all, header and body, from when ReadRequest began to wait for it.
  void ReadBody() {
    if (parser_->is_done()) return OnRequest();
    if (upload_) stream_.expires_after(kRequestTimeout);
    http::async_read_some(stream_, buffer_, *parser_,
                          [self = shared_from_this()](beast::error_code ec, std::size_t) {
                            if (ec == http::error::body_limit) return self->BodyTooLarge();
                            if (ec) return self->Close();
                            self->ReadBody();
                          });
  }

  // The rest of the body is unread: answer, then close gracefully.
  void BodyTooLarge() {
    keep_alive_ = false;
    drain_on_close_ = true;
    encoding_ = ParseContentType(std::string(parser_->get()[http::field::content_type]))
                    .value_or(WebEncoding::kBinary);
    cors_origin_ = AllowedOrigin(parser_->get());
    SendTrailersOnly(8, "request body larger than " + std::to_string(body_limit()) + " bytes (" +
                            (upload_ ? "http-max-upload-mb" : "max-message-mb") + ")");
  }

  void OnRequest() {
    auto& req = parser_->get();
    keep_alive_ = req.keep_alive();
    cors_origin_ = AllowedOrigin(req);
    if (req.method() == http::verb::options) return Preflight(req);
    if (req.method() == http::verb::post) return HandlePost(req);
    if (req.method() == http::verb::get || req.method() == http::verb::head) {
      return HandleStatic(req);
    }
    SendText(http::status::method_not_allowed, "method not allowed\n");
  }

  std::string AllowedOrigin(const http::request<http::string_body>& req) const {
    const auto it = req.find(http::field::origin);
    if (it == req.end()) return "";
    const std::string origin(it->value());
    for (const auto& allowed : server_->options.cors_origins) {
      if (origin == allowed) return origin;
    }
    return "";
  }

  template <class Fields>
  void AddCors(Fields& res) const {
    if (cors_origin_.empty()) return;
    res.set(http::field::access_control_allow_origin, cors_origin_);
    res.set(http::field::vary, "Origin");
    res.set(http::field::access_control_expose_headers, "grpc-status, grpc-message");
  }

  void Preflight(const http::request<http::string_body>& req) {
    if (cors_origin_.empty()) {
      // Not a configured origin (or no Origin at all): no CORS headers.
      SendText(http::status::forbidden, "origin not allowed\n");
      return;
    }
    auto res = std::make_shared<http::response<http::string_body>>(http::status::no_content,
                                                                   req.version());
    AddCors(*res);
    res->set(http::field::access_control_allow_methods, "POST, GET, OPTIONS");
    res->set(http::field::access_control_allow_headers,
             "authorization, content-type, x-grpc-web, x-user-agent, grpc-timeout");
    res->set(http::field::access_control_max_age, "600");
    Send(res);
  }

  void HandleStatic(const http::request<http::string_body>& req) {
    std::optional<fs::path> file;
    if (!server_->root.empty()) file = ResolveStatic(server_->root, SV(req.target()));
    if (!file) return SendText(http::status::not_found, "not found\n");
    http::file_body::value_type body;
    beast::error_code ec;
    body.open(file->c_str(), beast::file_mode::scan, ec);
    if (ec) return SendText(http::status::not_found, "not found\n");
    const auto size = body.size();
    auto res = std::make_shared<http::response<http::file_body>>(
        std::piecewise_construct, std::make_tuple(std::move(body)),
        std::make_tuple(http::status::ok, req.version()));
    res->set(http::field::content_type, ContentTypeFor(*file));
    res->set("X-Content-Type-Options", "nosniff");
    res->set(http::field::cache_control, "no-cache");
    AddCors(*res);
    res->content_length(size);
    res->keep_alive(keep_alive_);
    if (req.method() == http::verb::head) {
      auto head =
          std::make_shared<http::response<http::empty_body>>(http::status::ok, req.version());
      head->base() = res->base();
      head->keep_alive(keep_alive_);
      return Send(head, /*skip_body=*/true);
    }
    Send(res);
  }

  void HandlePost(http::request<http::string_body>& req) {
    const auto encoding = ParseContentType(std::string(req[http::field::content_type]));
    if (!encoding) {
      return SendText(http::status::unsupported_media_type,
                      "expected content-type application/grpc-web+proto or "
                      "application/grpc-web-text\n");
    }
    encoding_ = *encoding;
    const std::string method(req.target().substr(0, req.target().find('?')));
    const MethodKind* kind = server_->Method(method);
    if (kind == nullptr) return SendTrailersOnly(12, "unknown method " + method);
    // A client-streamed method's messages all come in the one body (browsers
    // cannot stream a request); both directions at once cannot be buffered.
    if (*kind == MethodKind::kBidi) {
      return SendTrailersOnly(
          12, method + " streams requests, which gRPC-Web cannot: use " +
                  (method == std::string(kService) + "Relight" ? "Solve" : "the gRPC port"));
    }
    std::string body = std::move(req.body());  // no copy: an upload may be large
    if (encoding_ == WebEncoding::kText) {
      auto decoded = Base64Decode(body);
      if (!decoded) return SendTrailersOnly(3, "grpc-web-text: request body is not base64");
      body = std::move(*decoded);
    }
    std::string error;
    bool too_large = false;
    const auto frames = ParseFrames(
        body, static_cast<std::size_t>(server_->options.max_message_bytes), &error, &too_large);
    if (!frames) return SendTrailersOnly(too_large ? 8 : 13, "grpc-web: " + error);
    error = CheckRequestFrames(*frames, *kind == MethodKind::kClientStreaming);
    if (!error.empty()) return SendTrailersOnly(13, "grpc-web: " + error);
    std::vector<std::pair<std::size_t, std::size_t>> messages;
    messages.reserve(frames->size());
    for (const Frame& f : *frames) {
      messages.emplace_back(static_cast<std::size_t>(f.payload.data() - body.data()),
                            f.payload.size());
    }

    auto call = std::make_shared<ForwardedCall>(server_, shared_from_this(), method);
    grpc::ClientContext* ctx = call->context();
    for (const auto& field : req) {
      const std::string name = Lower(std::string(field.name_string()));
      if (name == "grpc-timeout") {
        if (const auto t = ParseGrpcTimeout(SV(field.value()))) {
          ctx->set_deadline(std::chrono::system_clock::now() + *t);
        }
      } else if (ForwardableHeader(name) && PrintableAscii(SV(field.value()))) {
        ctx->AddMetadata(name, std::string(field.value()));
      }
    }
    if (!server_->Register(call)) {
      return SendTrailersOnly(14, "relightd is shutting down");
    }
    call_ = call;
    messages_ = 0;
    headers_sent_ = false;
    closing_ = false;
    stream_.expires_never();
    WatchSocket();
    call->Start(server_->stub.get(), call, std::move(body), std::move(messages));
  }

  // While a call streams, read the socket too: EOF or an error means the
  // client went away, and the call is cancelled. Bytes (a pipelined request)
  // are kept for the next request.
  void WatchSocket() {
    if (watching_ || buffer_.size() >= kMaxPipelinedBytes) return;
    watching_ = true;
    stream_.async_read_some(
        buffer_.prepare(4096), [self = shared_from_this()](beast::error_code ec, std::size_t n) {
          self->watching_ = false;
          if (!ec) {
            self->buffer_.commit(n);
            if (self->next_request_after_watch_) {
              self->next_request_after_watch_ = false;
              self->ReadRequest();
            } else if (self->call_) {
              self->WatchSocket();
            }
            return;
          }
          if (ec == net::error::operation_aborted && self->next_request_after_watch_) {
            self->next_request_after_watch_ = false;
            self->ReadRequest();
            return;
          }
          self->ClientGone();
        });
  }

  void ClientGone() {
    if (closing_) return;
    closing_ = true;
    if (call_) {
      RELIGHT_LOG("gRPC-Web: client went away; cancelling %s after %d message(s)",
                  call_->method().c_str(), messages_);
      call_->Cancel();
    }
  }

  std::string Encode(std::string frame) const {
    return encoding_ == WebEncoding::kText ? Base64Encode(frame) : frame;
  }

  std::string ContentType() const {
    return encoding_ == WebEncoding::kText ? "application/grpc-web-text+proto"
                                           : "application/grpc-web+proto";
  }

  void OnCallMessage(std::string bytes) {
    if (closing_) return call_->Abandon();
    ++messages_;
    auto chunk = std::make_shared<std::string>(Encode(EncodeFrame(kDataFrame, bytes)));
    if (!headers_sent_) {
      headers_sent_ = true;
      serializer_.reset();  // it refers to the previous response
      stream_res_.emplace(http::status::ok, parser_->get().version());
      stream_res_->set(http::field::content_type, ContentType());
      AddCors(*stream_res_);
      stream_res_->keep_alive(keep_alive_);
      stream_res_->chunked(true);
      serializer_.emplace(*stream_res_);
      http::async_write_header(
          stream_, *serializer_,
          [self = shared_from_this(), chunk](beast::error_code ec, std::size_t) {
            if (ec) return self->WriteFailed();
            self->WriteChunk(chunk);
          });
      return;
    }
    WriteChunk(chunk);
  }

  void WriteChunk(std::shared_ptr<std::string> chunk) {
    net::async_write(stream_, http::make_chunk(net::buffer(*chunk)),
                     [self = shared_from_this(), chunk](beast::error_code ec, std::size_t) {
                       if (ec) return self->WriteFailed();
                       if (self->closing_) return self->call_->Abandon();
                       self->call_->Next();
                     });
  }

  void WriteFailed() {
    ClientGone();
    call_->Abandon();
  }

  void OnCallDone(int code, const std::string& message) {
    call_.reset();
    if (closing_) return Close();
    if (!headers_sent_) return SendTrailersOnly(code, message);
    auto trailer = std::make_shared<std::string>(Encode(TrailerFrame(code, message)));
    net::async_write(stream_, http::make_chunk(net::buffer(*trailer)),
                     [self = shared_from_this(), trailer](beast::error_code ec, std::size_t) {
                       if (ec) return self->Close();
                       net::async_write(self->stream_, http::make_chunk_last(),
                                        [self](beast::error_code ec2, std::size_t) {
                                          if (ec2) return self->Close();
                                          self->Finished();
                                        });
                     });
  }

  // A response is complete: the next request, or the end.
  void Finished() {
    if (!keep_alive_) return Close();
    if (watching_) {
      next_request_after_watch_ = true;
      stream_.socket().cancel();
      return;
    }
    ReadRequest();
  }

  void SendTrailersOnly(int code, const std::string& message) {
    const int version = parser_ ? parser_->get().version() : 11;
    auto res = std::make_shared<http::response<http::string_body>>(http::status::ok, version);
    res->set(http::field::content_type, ContentType());
    res->set("grpc-status", std::to_string(code));
    if (!message.empty()) res->set("grpc-message", PercentEncode(message));
    AddCors(*res);
    res->body() = Encode(TrailerFrame(code, message));
    Send(res);
  }

  void SendText(http::status status, std::string text) {
    auto res = std::make_shared<http::response<http::string_body>>(
        status, parser_ ? parser_->get().version() : 11);
    res->set(http::field::content_type, "text/plain; charset=utf-8");
    AddCors(*res);
    res->body() = std::move(text);
    Send(res);
  }

  template <class Response>
  void Send(std::shared_ptr<Response> res, bool skip_body = false) {
    res->keep_alive(keep_alive_);
    if (!skip_body) res->prepare_payload();
    stream_.expires_after(kRequestTimeout);
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
                        if (ec) return self->Close();
                        self->Finished();
                      });
  }

  void Close() {
    beast::error_code ignored;
    if (drain_on_close_) {
      // Closing with unread bytes would reset the connection and could
      // destroy the answer in flight: stop sending, discard what comes, close.
      drain_on_close_ = false;
      stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
      stream_.expires_after(std::chrono::seconds(5));
      return Drain();
    }
    stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
    stream_.socket().close(ignored);
  }

  void Drain() {
    buffer_.clear();
    stream_.async_read_some(buffer_.prepare(64 << 10),
                            [self = shared_from_this()](beast::error_code ec, std::size_t) {
                              if (ec) return self->Close();
                              self->Drain();
                            });
  }

  HttpServer::Impl* const server_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  bool upload_ = false;  // the request is to a client-streamed method
  bool keep_alive_ = true;
  std::string cors_origin_;
  WebEncoding encoding_ = WebEncoding::kBinary;
  // The call in progress, and its response.
  std::shared_ptr<ForwardedCall> call_;
  std::optional<http::response<http::empty_body>> stream_res_;
  std::optional<http::response_serializer<http::empty_body>> serializer_;
  int messages_ = 0;
  bool headers_sent_ = false, closing_ = false, watching_ = false;
  bool next_request_after_watch_ = false;
  bool drain_on_close_ = false;
};

void ForwardedCall::Start(grpc::GenericStub* stub, std::shared_ptr<ForwardedCall> self,
                          std::string body,
                          std::vector<std::pair<std::size_t, std::size_t>> messages) {
  self_ = std::move(self);
  body_ = std::move(body);
  messages_ = std::move(messages);
  stub->PrepareBidiStreamingCall(&context_, method_, grpc::StubOptions(), this);
  WriteNext();
  AddHold();
  StartRead(&response_);
  StartCall();
}

void ForwardedCall::WriteNext() {
  if (messages_.empty()) {
    StartWritesDone();
    return;
  }
  const auto [at, size] = messages_[next_++];
  grpc::Slice slice(body_.data() + at, size);  // a copy of this message only
  request_ = grpc::ByteBuffer(&slice, 1);
  if (next_ == messages_.size()) {
    StartWriteLast(&request_, grpc::WriteOptions());
  } else {
    StartWrite(&request_);
  }
}

void ForwardedCall::OnWriteDone(bool ok) {
  // From a reaction, so the next write needs no hold. Not ok: the call is
  // ending (the service answered early, or it was cancelled); OnDone follows.
  if (ok && next_ < messages_.size()) return WriteNext();
  request_.Clear();
  std::string().swap(body_);
}

void ForwardedCall::OnReadDone(bool ok) {
  if (!ok) {
    RemoveHold();
    return;
  }
  grpc::Slice slice;
  std::string bytes;
  if (response_.TrySingleSlice(&slice).ok()) {
    bytes.assign(reinterpret_cast<const char*>(slice.begin()), slice.size());
  } else {
    std::vector<grpc::Slice> slices;
    (void)response_.Dump(&slices);
    for (const auto& s : slices) bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  }
  response_.Clear();
  session_->PostMessage(std::move(bytes));
}

void ForwardedCall::OnDone(const grpc::Status& status) {
  session_->PostDone(static_cast<int>(status.error_code()), status.error_message());
  session_.reset();
  server_->Unregister(this);
  self_.reset();  // may delete this
}

void HttpServer::Impl::Accept() {
  acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
    if (ec == net::error::operation_aborted || !acceptor.is_open()) return;
    if (!ec) {
      // A response goes out as several small writes (headers, each message,
      // the trailers): with Nagle's algorithm each write after the first
      // waits for the browser's delayed ACK, tens of milliseconds a relight.
      beast::error_code ignored;
      socket.set_option(tcp::no_delay(true), ignored);
      std::make_shared<Session>(this, std::move(socket))->Run();
    }
    Accept();
  });
}

std::string NormalizeHttpListen(const std::string& address) {
  if (address.find(':') == std::string::npos) return "127.0.0.1:" + address;
  if (address[0] == ':') return "127.0.0.1" + address;
  return address;
}

StatusOr<std::unique_ptr<HttpServer>> HttpServer::Create(const HttpOptions& options,
                                                         std::shared_ptr<grpc::Channel> channel) {
  auto impl = std::make_shared<Impl>();
  impl->options = options;
  const std::string address = NormalizeHttpListen(options.listen_address);
  const std::size_t colon = address.rfind(':');
  std::string host = address.substr(0, colon);
  const std::string port = address.substr(colon + 1);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  if (port.empty() || port.find_first_not_of("0123456789") != std::string::npos) {
    return InvalidArgumentError("--http-listen=" + options.listen_address + ": expected HOST:PORT");
  }
  if (!options.root.empty()) {
    std::error_code ec;
    impl->root = fs::canonical(options.root, ec);
    if (ec || !fs::is_directory(impl->root)) {
      return InvalidArgumentError("--http-root=" + options.root + ": not a directory");
    }
  }
  // The methods and their kinds, from the service's own descriptor.
  const google::protobuf::ServiceDescriptor* service =
      v1::ListScenesRequest::descriptor()->file()->FindServiceByName("Relight");
  if (service == nullptr) return InternalError("relight.v1.Relight descriptor missing");
  for (int i = 0; i < service->method_count(); ++i) {
    const auto* m = service->method(i);
    const MethodKind kind =
        m->client_streaming()
            ? (m->server_streaming() ? MethodKind::kBidi : MethodKind::kClientStreaming)
            : (m->server_streaming() ? MethodKind::kServerStreaming : MethodKind::kUnary);
    impl->methods[kService + m->name()] = kind;
  }
  impl->channel = std::move(channel);
  impl->stub = std::make_unique<grpc::GenericStub>(impl->channel);

  beast::error_code ec;
  tcp::resolver resolver(impl->ioc);
  const auto endpoints = resolver.resolve(host, port, tcp::resolver::passive, ec);
  if (ec || endpoints.empty()) {
    return UnavailableError("cannot listen on " + address + ": " + ec.message());
  }
  const tcp::endpoint endpoint = *endpoints.begin();
  impl->acceptor.open(endpoint.protocol(), ec);
  if (!ec) impl->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(endpoint, ec);
  if (!ec) impl->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) {
    const std::string reason = ec == net::error::address_in_use
                                   ? "address already in use (another relightd?)"
                                   : ec.message();
    return UnavailableError("cannot listen on " + address + ": " + reason);
  }
  impl->port = impl->acceptor.local_endpoint().port();
  impl->Accept();
  for (int i = 0; i < std::max(1, options.threads); ++i) {
    impl->threads.emplace_back([raw = impl.get()] { raw->ioc.run(); });
  }
  RELIGHT_LOG("gRPC-Web listening on %s (http port %d, plaintext%s%s%s)", address.c_str(),
              impl->port, impl->root.empty() ? "" : ", files from ",
              impl->root.empty() ? "" : impl->root.c_str(),
              options.cors_origins.empty() ? "" : ", CORS for configured origins");
  return std::unique_ptr<HttpServer>(new HttpServer(std::move(impl)));
}

HttpServer::HttpServer(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}

HttpServer::~HttpServer() { Shutdown(); }

int HttpServer::port() const { return impl_->port; }

void HttpServer::Shutdown() {
  std::vector<std::shared_ptr<ForwardedCall>> live;
  {
    MutexLock lock(&impl_->mu);
    if (impl_->shut_down) return;
    impl_->shut_down = true;
    for (const auto& [raw, weak] : impl_->calls) {
      if (auto call = weak.lock()) live.push_back(std::move(call));
    }
  }
  // Outside the lock: a cancelled call may finish (and unregister) at once.
  for (const auto& call : live) call->Cancel();
  live.clear();
  net::post(impl_->ioc, [impl = impl_.get()] {
    beast::error_code ignored;
    impl->acceptor.close(ignored);
  });
  {
    MutexLock lock(&impl_->mu);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    bool logged = false;
    while (!impl_->calls.empty()) {
      if (logged) {
        impl_->cv.Wait(&impl_->mu);
      } else if (impl_->cv.WaitUntil(&impl_->mu, deadline) == std::cv_status::timeout) {
        RELIGHT_LOG("gRPC-Web: %zu call(s) did not finish within 10 s of cancelling; waiting",
                    impl_->calls.size());
        logged = true;
      }
    }
  }
  impl_->ioc.stop();
  for (auto& t : impl_->threads) t.join();
  impl_->threads.clear();
}

}  // namespace relight::web
