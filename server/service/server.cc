#include "server/service/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <thread>

#include "server/common/log.h"
#include "server/engine/parallel.h"
#include "server/engine/rfp_cholesky.h"

namespace relight::service {
namespace {

// Why gRPC could not bind `address` (host:port, [v6]:port, ipv4:/ipv6:
// prefixes), found by binding a plain socket the way gRPC does (SO_REUSEADDR,
// no SO_REUSEPORT): gRPC's Status for it reaches only its own log. "" when
// the address is not a TCP one or the probe binds (the failure was not the
// bind).
std::string BindFailureReason(const std::string& address) {
  std::string host = address;
  if (host.rfind("ipv4:", 0) == 0 || host.rfind("ipv6:", 0) == 0) host = host.substr(5);
  const std::size_t colon = host.rfind(':');
  if (host.rfind("unix:", 0) == 0 || colon == std::string::npos) return "";
  const std::string port = host.substr(colon + 1);
  host = host.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  addrinfo hints{};
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  if (getaddrinfo(host.empty() ? nullptr : host.c_str(), port.c_str(), &hints, &found) != 0) {
    return "";
  }
  int error = 0;
  for (addrinfo* a = found; a != nullptr && error == 0; a = a->ai_next) {
    const int fd = socket(a->ai_family, a->ai_socktype, a->ai_protocol);
    if (fd < 0) continue;
    const int on = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &on, sizeof(on));
    if (bind(fd, a->ai_addr, a->ai_addrlen) != 0) error = errno;
    close(fd);
  }
  freeaddrinfo(found);
  if (error == EADDRINUSE) return "address already in use (another relightd?)";
  return error == 0 ? "" : std::strerror(error);
}

}  // namespace

bool IsLoopbackAddress(const std::string& address) {
  if (address.rfind("unix:", 0) == 0) return true;
  std::string host = address;
  if (host.rfind("ipv4:", 0) == 0) host = host.substr(5);
  if (host.rfind("ipv6:", 0) == 0) host = host.substr(5);
  if (!host.empty() && host[0] == '[') return host.rfind("[::1]", 0) == 0;
  host = host.substr(0, host.rfind(':'));
  return host == "localhost" || host.rfind("127.", 0) == 0;
}

StatusOr<std::unique_ptr<RelightServer>> RelightServer::Create(const ServerOptions& options) {
  if (options.listen_address.empty()) return InvalidArgumentError("listen address is empty");
  const bool tls = !options.tls_cert_pem.empty() || !options.tls_key_pem.empty();
  if (tls && (options.tls_cert_pem.empty() || options.tls_key_pem.empty())) {
    return InvalidArgumentError("TLS needs both a certificate and a key");
  }
  if (!tls && !options.allow_insecure_remote && !IsLoopbackAddress(options.listen_address)) {
    return InvalidArgumentError("refusing plaintext on non-loopback address " +
                                options.listen_address +
                                ": configure TLS, or force it with --allow-insecure-remote");
  }
  std::unique_ptr<RelightServer> s(new RelightServer());
  s->options_ = options;
  // One factorization worker and one solve worker, each driving every BLAS
  // thread: the cores are shared by BLAS calls, not split between pools.
  const int cores = options.threads > 0 ? options.threads : engine::HardwareThreads();
  engine::SetBlasNumThreads(cores);

  storage::SqliteSceneStore::Options store_options;
  store_options.budget_bytes = options.cache_budget_bytes;
  store_options.sync = options.store_sync;
  RELIGHT_ASSIGN_OR_RETURN(s->store_,
                           storage::SqliteSceneStore::Open(options.db_path, store_options));
  RELIGHT_ASSIGN_OR_RETURN(s->manager_, SceneManager::Create(options.scenes, s->store_.get()));
  s->batcher_ = std::make_unique<SolveBatcher>(options.batching);
  RelightService::Options service_options;
  service_options.token = options.token;
  service_options.limits = options.scenes.limits;
  s->service_ = std::make_unique<RelightService>(service_options, s->manager_.get(),
                                                 s->batcher_.get(), s->store_.get());

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  std::shared_ptr<grpc::ServerCredentials> creds;
  if (tls) {
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({options.tls_key_pem, options.tls_cert_pem});
    creds = grpc::SslServerCredentials(ssl);
  } else {
    creds = grpc::InsecureServerCredentials();
  }
  builder.AddListeningPort(options.listen_address, creds, &s->port_);
  builder.RegisterService(s->service_.get());
  builder.SetMaxReceiveMessageSize(options.max_message_bytes);
  builder.SetMaxSendMessageSize(options.max_message_bytes);
  // Keepalive: detect dead clients of long Relight streams within a minute.
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 30000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 10000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10000);
  // gRPC sets SO_REUSEPORT by default, so a second relightd on a taken port
  // would bind too and the kernel would split new connections between the two
  // servers (each knowing only its own scenes). Off, the bind fails instead.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  s->server_ = builder.BuildAndStart();
  // A failed bind leaves no server and the selected port 0.
  if (!s->server_ || s->port_ == 0) {
    const std::string reason = BindFailureReason(options.listen_address);
    return UnavailableError("cannot listen on " + options.listen_address +
                            (reason.empty() ? "" : ": " + reason));
  }
  s->server_->GetHealthCheckService()->SetServingStatus(true);
  RELIGHT_LOG("listening on %s (port %d, %s%s), database %s, %d cores, BLAS %s",
              options.listen_address.c_str(), s->port_, tls ? "TLS" : "plaintext",
              options.token.empty() ? "" : ", token auth", options.db_path.c_str(), cores,
              engine::BlasCoreName().c_str());
  return s;
}

RelightServer::~RelightServer() { Shutdown(); }

std::shared_ptr<grpc::Channel> RelightServer::InProcessChannel() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options_.max_message_bytes);
  args.SetMaxSendMessageSize(options_.max_message_bytes);
  return server_->InProcessChannel(args);
}

void RelightServer::Wait() {
  if (server_) server_->Wait();
}

void RelightServer::Shutdown(std::chrono::milliseconds grace) {
  {
    MutexLock lock(&mu_);
    if (shut_down_) return;
    shut_down_ = true;
  }
  RELIGHT_LOG("shutting down: draining RPCs for up to %lld ms",
              static_cast<long long>(grace.count()));
  if (server_) {
    server_->GetHealthCheckService()->SetServingStatus(false);
    server_->Shutdown(std::chrono::system_clock::now() + grace);
  }
  if (batcher_) batcher_->Shutdown();
  if (service_) service_->Shutdown();
  if (manager_) manager_->Shutdown();
  service_.reset();
  manager_.reset();
  batcher_.reset();
  store_.reset();  // closes the database (WAL checkpointed by SQLite)
  RELIGHT_LOG("shut down");
}

}  // namespace relight::service
