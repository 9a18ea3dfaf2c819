// The gRPC-Web wire format (https://github.com/grpc/grpc/blob/master/doc/PROTOCOL-WEB.md),
// as pure functions: message and trailer frames, the base64 of
// application/grpc-web-text, percent-encoded grpc-message, grpc-timeout.
// No I/O here; server/web/http_server.h speaks HTTP with them.
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace relight::web {

// Frame flags: bit 7 marks the trailer frame, bit 0 a compressed message.
inline constexpr uint8_t kDataFrame = 0x00;
inline constexpr uint8_t kCompressedFlag = 0x01;
inline constexpr uint8_t kTrailerFrame = 0x80;
inline constexpr std::size_t kFrameHeaderBytes = 5;

enum class WebEncoding { kBinary, kText };

// application/grpc-web, application/grpc-web+proto (binary) or
// application/grpc-web-text, application/grpc-web-text+proto (base64);
// parameters after ';' are ignored. nullopt for anything else (including
// +json: only the proto codec is served).
std::optional<WebEncoding> ParseContentType(std::string_view content_type);

// flag, 4-byte big-endian length, payload.
std::string EncodeFrame(uint8_t flag, std::string_view payload);
// The trailer frame: "grpc-status: N\r\ngrpc-message: <percent-encoded>\r\n"
// (no grpc-message line when `message` is empty).
std::string TrailerFrame(int code, std::string_view message);

struct Frame {
  uint8_t flag = 0;
  std::string_view payload;  // into the body given to ParseFrames
};
// Splits a request body into frames, in order; their payloads are views into
// `body` (nothing is copied), valid while it is. An empty body is no frames.
// On failure returns nullopt and sets *error ("truncated frame header",
// "frame declares N bytes, M follow", ...). Frames declaring more than
// `max_payload` bytes fail with *too_large set (before the payload is looked
// at, so a huge length is never buffered).
std::optional<std::vector<Frame>> ParseFrames(std::string_view body, std::size_t max_payload,
                                              std::string* error, bool* too_large);

// What a request may carry: message frames only (flag 0x00; a compressed or
// trailer frame is refused), exactly one for a unary or server-streaming
// method, and any number, none included, for a client-streaming one (sent
// buffered, in one body). "" if the frames are acceptable, else the reason
// ("expected one request message, got 2 frame(s)", ...).
std::string CheckRequestFrames(const std::vector<Frame>& frames, bool client_streaming);

// RFC 4648 base64 with padding.
std::string Base64Encode(std::string_view bytes);
// Decodes concatenated padded base64 segments ("AAA=AAA=" is two segments,
// as grpc-web-text clients may send one per frame); whitespace is not
// allowed. nullopt on any other character or a bad length.
std::optional<std::string> Base64Decode(std::string_view text);

// grpc-message encoding: bytes outside 0x20..0x7e and '%' as %XX.
std::string PercentEncode(std::string_view message);
std::string PercentDecode(std::string_view encoded);

// grpc-timeout: 1-8 digits and a unit H, M, S, m, u, n. nullopt if malformed.
std::optional<std::chrono::nanoseconds> ParseGrpcTimeout(std::string_view value);

}  // namespace relight::web
