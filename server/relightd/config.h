// relightd's configuration: command-line flags and an optional config file
// with the same keys ("key = value" lines, '#' comments). Flags override the
// file. Every key is documented in docs/operations.md and by --help.
#pragma once

#include <string>
#include <vector>

#include "server/common/status.h"
#include "server/service/server.h"
#include "server/web/http_server.h"

namespace relight::relightd {

// Parses argv (and the file named by --config). On --help sets *help to the
// usage text and returns OK. INVALID_ARGUMENT naming the flag or the file and
// line for anything malformed; unreadable token/TLS files are reported too.
Status ParseConfig(const std::vector<std::string>& args, service::ServerOptions* options,
                   std::string* help);
// The same, also filling the HTTP port's options (--http-*). http->listen_address
// stays empty unless --http-listen is given (then nothing new listens). Also
// refuses --http-listen with TLS (the HTTP port has none yet) and plaintext
// HTTP on a non-loopback address without --allow-insecure-remote.
Status ParseConfig(const std::vector<std::string>& args, service::ServerOptions* options,
                   web::HttpOptions* http, std::string* help);

}  // namespace relight::relightd
