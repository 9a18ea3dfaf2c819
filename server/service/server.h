// RelightServer: one running relight service: the SQLite store, the scene
// manager, the solve batcher, and the gRPC server with health checking and
// reflection, wired together and sized so BLAS threads and the server's own
// threads do not oversubscribe the cores.
//
// Create() opens everything and starts listening; Shutdown() stops accepting,
// cancels or finishes in-flight work, flushes, and returns (graceful). The
// destructor calls Shutdown(). Thread-safe: Shutdown may be called from a
// signal-handling thread while RPCs are running.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>

#include "server/common/mutex.h"
#include "server/common/status.h"
#include "server/service/relight_service.h"
#include "server/service/scene_manager.h"
#include "server/service/solve_batcher.h"
#include "storage/sqlite_scene_store.h"

namespace relight::service {

struct ServerOptions {
  // host:port; port 0 picks a free port (see RelightServer::port()). A port
  // that is in use is an error, never shared.
  std::string listen_address = "127.0.0.1:50051";
  // Plaintext is refused on a non-loopback address unless this is set.
  bool allow_insecure_remote = false;
  std::string db_path = "./relight.db";
  int64_t cache_budget_bytes = 0;         // SQLite cache size budget, 0 = unlimited
  std::string token;                      // bearer token; "" = no authentication
  std::string tls_cert_pem, tls_key_pem;  // both set: TLS
  int threads = 0;                        // cores to use; 0 = all
  int max_message_bytes = 64 << 20;
  SceneManagerOptions scenes;
  SolveBatcher::Options batching;
  bool store_sync = true;  // fsync every committed write
};

class RelightServer {
 public:
  // Errors: INVALID_ARGUMENT (bad options, plaintext on a remote address),
  // the store's open errors, UNAVAILABLE when the address cannot be bound,
  // naming it and the reason ("address already in use (another relightd?)").
  // A taken port is always refused: SO_REUSEPORT is off, so two servers never
  // share a port (and split its connections) by accident.
  static StatusOr<std::unique_ptr<RelightServer>> Create(const ServerOptions& options);
  ~RelightServer();
  RelightServer(const RelightServer&) = delete;
  RelightServer& operator=(const RelightServer&) = delete;

  int port() const { return port_; }
  // A channel to this server that does not touch the network.
  std::shared_ptr<grpc::Channel> InProcessChannel();
  // Blocks until Shutdown() has completed.
  void Wait();
  // Graceful: stop accepting, give RPCs `grace` to finish, cancel the rest,
  // stop solves and jobs, close the store. Idempotent.
  void Shutdown(std::chrono::milliseconds grace = std::chrono::milliseconds(5000)) EXCLUDES(mu_);

  SceneManager* manager() { return manager_.get(); }

 private:
  RelightServer() = default;

  ServerOptions options_;
  std::unique_ptr<storage::SqliteSceneStore> store_;
  std::unique_ptr<SceneManager> manager_;
  std::unique_ptr<SolveBatcher> batcher_;
  std::unique_ptr<RelightService> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  Mutex mu_;
  bool shut_down_ GUARDED_BY(mu_) = false;
};

// True for 127.0.0.0/8, localhost, [::1] and unix: addresses.
bool IsLoopbackAddress(const std::string& address);

}  // namespace relight::service
