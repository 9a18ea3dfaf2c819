#include "server/relightd/config.h"

#include <charconv>
#include <fstream>
#include <map>
#include <sstream>

namespace relight::relightd {
namespace {

constexpr const char* kUsage = R"(relightd: the relight relighting server

usage: relightd [--key=value | --key value]...

  --config=FILE              read keys from FILE ("key = value" lines)
  --listen=HOST:PORT         listen address (default 127.0.0.1:50051; a port in use is an error)
  --allow-insecure-remote    allow plaintext on a non-loopback address
  --db=PATH                  SQLite cache file (default ./relight.db)
  --cache-budget-mb=N        cache size budget, least recently used out (0 = unlimited)
  --memory-budget-mb=N       resident factors budget (default half of the machine's memory)
  --job-memory-mb=N          memory one factorization may use (default 85% of the machine's);
                             it sets how many patches a scene may have
  --threads=N                cores to use (default all)
  --factor-queue=N           queued + running factorizations (default 16)
  --max-patches=N            patches per scene (default 0: what --job-memory-mb holds)
  --max-upload-mb=N          bytes per upload (default 256)
  --max-message-mb=N         gRPC message size limit (default 64)
  --batch-window-us=N        solve batching window (default 1000)
  --max-batch=N              requests per batched solve (default 64)
  --token-file=FILE          require "authorization: Bearer <token>" (token = file contents)
  --tls-cert=FILE            PEM certificate chain (with --tls-key: serve TLS)
  --tls-key=FILE             PEM private key
  --http-listen=HOST:PORT    also serve gRPC-Web and static files over HTTP/1.1 (default off;
                             PORT alone means 127.0.0.1:PORT; port 0 picks a free one)
  --http-root=DIR            static files for the HTTP port (default none)
  --http-cors-origin=ORIGIN  allow this browser origin cross-origin (repeatable)
  --http-max-upload-mb=N     request body of an UploadScene over the HTTP port, as sent
                             (default 256)
  --help                     this text
)";

Status ReadFile(const std::string& path, const std::string& what, std::string* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return InvalidArgumentError("cannot read " + what + " file " + path);
  std::ostringstream s;
  s << in.rdbuf();
  *out = s.str();
  return OkStatus();
}

Status ParseInt(const std::string& key, const std::string& value, int64_t min, int64_t* out) {
  int64_t v = 0;
  auto [ptr, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
  if (ec != std::errc() || ptr != value.data() + value.size() || v < min) {
    return InvalidArgumentError("--" + key + "=" + value +
                                ": expected an integer >= " + std::to_string(min));
  }
  *out = v;
  return OkStatus();
}

Status Apply(const std::string& key, const std::string& value, service::ServerOptions* o,
             web::HttpOptions* http) {
  int64_t v = 0;
  if (key == "http-listen") {
    if (value.empty()) return InvalidArgumentError("--http-listen needs HOST:PORT");
    http->listen_address = web::NormalizeHttpListen(value);
  } else if (key == "http-root") {
    http->root = value;
  } else if (key == "http-cors-origin") {
    if (value.empty()) return InvalidArgumentError("--http-cors-origin needs an origin");
    http->cors_origins.push_back(value);
  } else if (key == "http-max-upload-mb") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 1, &v));
    http->max_upload_bytes = static_cast<std::size_t>(v) << 20;
  } else if (key == "listen") {
    o->listen_address = value;
  } else if (key == "allow-insecure-remote") {
    o->allow_insecure_remote = value.empty() || value == "true" || value == "1";
  } else if (key == "db") {
    o->db_path = value;
  } else if (key == "cache-budget-mb") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 0, &v));
    o->cache_budget_bytes = v << 20;
  } else if (key == "memory-budget-mb") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 1, &v));
    o->scenes.memory_budget_bytes = static_cast<uint64_t>(v) << 20;
  } else if (key == "job-memory-mb") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 1, &v));
    o->scenes.job_memory_bytes = static_cast<uint64_t>(v) << 20;
  } else if (key == "threads") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 0, &v));
    o->threads = static_cast<int>(v);
  } else if (key == "factor-queue") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 1, &v));
    o->scenes.max_queued_jobs = static_cast<int>(v);
  } else if (key == "max-patches") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 0, &v));
    o->scenes.limits.scene.max_patches = v;
  } else if (key == "max-upload-mb") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 1, &v));
    o->scenes.limits.max_upload_bytes = static_cast<uint64_t>(v) << 20;
  } else if (key == "max-message-mb") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 1, &v));
    o->max_message_bytes = static_cast<int>(v << 20);
  } else if (key == "batch-window-us") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 0, &v));
    o->batching.window = std::chrono::microseconds(v);
  } else if (key == "max-batch") {
    RELIGHT_RETURN_IF_ERROR(ParseInt(key, value, 1, &v));
    o->batching.max_batch = static_cast<int>(v);
  } else if (key == "token-file") {
    RELIGHT_RETURN_IF_ERROR(ReadFile(value, "token", &o->token));
    while (!o->token.empty() &&
           (o->token.back() == '\n' || o->token.back() == '\r' || o->token.back() == ' ')) {
      o->token.pop_back();
    }
    if (o->token.empty()) return InvalidArgumentError("token file " + value + " is empty");
  } else if (key == "tls-cert") {
    RELIGHT_RETURN_IF_ERROR(ReadFile(value, "TLS certificate", &o->tls_cert_pem));
  } else if (key == "tls-key") {
    RELIGHT_RETURN_IF_ERROR(ReadFile(value, "TLS key", &o->tls_key_pem));
  } else {
    return InvalidArgumentError("unknown option --" + key + " (see --help)");
  }
  return OkStatus();
}

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

}  // namespace

Status ParseConfig(const std::vector<std::string>& args, service::ServerOptions* options,
                   std::string* help) {
  web::HttpOptions http;
  return ParseConfig(args, options, &http, help);
}

Status ParseConfig(const std::vector<std::string>& args, service::ServerOptions* options,
                   web::HttpOptions* http, std::string* help) {
  // key -> value in order; the config file's keys go first so flags win.
  std::vector<std::pair<std::string, std::string>> flags;
  std::string config_path;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--help" || a == "-h") {
      *help = kUsage;
      return OkStatus();
    }
    if (a.rfind("--", 0) != 0)
      return InvalidArgumentError("unexpected argument " + a + " (see --help)");
    std::string key = a.substr(2), value;
    if (const auto eq = key.find('='); eq != std::string::npos) {
      value = key.substr(eq + 1);
      key = key.substr(0, eq);
    } else if (key != "allow-insecure-remote") {
      if (i + 1 >= args.size()) return InvalidArgumentError("--" + key + " needs a value");
      value = args[++i];
    }
    if (key == "config") {
      config_path = value;
    } else {
      flags.emplace_back(key, value);
    }
  }
  if (!config_path.empty()) {
    std::ifstream in(config_path);
    if (!in) return InvalidArgumentError("cannot read config file " + config_path);
    std::string line;
    for (int number = 1; std::getline(in, line); ++number) {
      line = Trim(line.substr(0, line.find('#')));
      if (line.empty()) continue;
      const auto eq = line.find('=');
      const std::string key = Trim(line.substr(0, eq));
      const std::string value = eq == std::string::npos ? "" : Trim(line.substr(eq + 1));
      Status s = Apply(key, value, options, http);
      if (!s.ok()) return s.WithContext(config_path + ":" + std::to_string(number));
    }
  }
  for (const auto& [key, value] : flags) {
    RELIGHT_RETURN_IF_ERROR(Apply(key, value, options, http));
  }
  http->max_message_bytes = options->max_message_bytes;
  if (!http->listen_address.empty()) {
    if (!options->tls_cert_pem.empty() || !options->tls_key_pem.empty()) {
      return InvalidArgumentError(
          "--http-listen serves plaintext only and TLS is configured (--tls-cert/--tls-key): "
          "put a TLS-terminating proxy in front of a loopback --http-listen instead "
          "(docs/web.md)");
    }
    if (!options->allow_insecure_remote && !service::IsLoopbackAddress(http->listen_address)) {
      return InvalidArgumentError("refusing plaintext HTTP on non-loopback address " +
                                  http->listen_address +
                                  ": keep --http-listen on loopback behind a TLS proxy, or "
                                  "force it with --allow-insecure-remote");
    }
  } else if (!http->root.empty() || !http->cors_origins.empty()) {
    return InvalidArgumentError("--http-root and --http-cors-origin need --http-listen");
  }
  return OkStatus();
}

}  // namespace relight::relightd
