// Shared pieces of the service tests: a temporary directory, the test
// scenes in wire form, a direct engine solve to compare the server with, and
// a running RelightServer reached in-process or over loopback TCP.
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "client/client.h"
#include "server/engine/radiosity_system.h"
#include "server/service/served_scene.h"
#include "server/service/server.h"
#include "tests/support/compare.h"
#include "tests/support/temp_dir.h"

namespace relight::testing {

// A closed unit box, faces inward: floor, ceiling (emitter group "ceiling"),
// back, front (group "front"), red left and green right walls.
client::SceneData BoxScene();
client::UploadOptions BoxUploadOptions(double max_edge_m = 0.25);

// The engine's own answer for a scene: meshes, computes G, factors, and
// solves directly, with the options the server would use.
class DirectSolver {
 public:
  DirectSolver(const client::SceneData& scene, const client::UploadOptions& options);
  int num_patches() const { return served_.num_patches(); }
  const service::ServedScene& served() const { return served_; }
  std::vector<float> Solve(const std::vector<float>& emission) const;
  // The dense emission a request describes (through the service's own
  // PlanRelight, which the service tests cover separately).
  std::vector<float> EmissionOf(const v1::RelightRequest& request) const;

 private:
  service::ServedScene served_;
};

enum class Transport { kInProcess, kTcp };

class ServerFixture {
 public:
  explicit ServerFixture(Transport transport, service::ServerOptions options = {});
  ~ServerFixture();

  // (Re)starts the server on the same database.
  void Restart();
  void Stop();
  client::Client& client() { return *client_; }
  std::unique_ptr<client::Client> NewClient(const std::string& token = "") const;
  service::RelightServer& server() { return *server_; }
  const TempDir& dir() const { return dir_; }
  service::ServerOptions& options() { return options_; }

 private:
  Transport transport_;
  TempDir dir_;
  service::ServerOptions options_;
  std::unique_ptr<service::RelightServer> server_;
  std::unique_ptr<client::Client> client_;
};

}  // namespace relight::testing
