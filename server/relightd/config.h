// relightd's configuration: command-line flags and an optional config file
// with the same keys ("key = value" lines, '#' comments). Flags override the
// file. Every key is documented in docs/operations.md and by --help.
#pragma once

#include <string>
#include <vector>

#include "server/common/status.h"
#include "server/service/server.h"

namespace relight::relightd {

// Parses argv (and the file named by --config). On --help sets *help to the
// usage text and returns OK. INVALID_ARGUMENT naming the flag or the file and
// line for anything malformed; unreadable token/TLS files are reported too.
Status ParseConfig(const std::vector<std::string>& args, service::ServerOptions* options,
                   std::string* help);

}  // namespace relight::relightd
