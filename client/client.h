// relight::client::Client: the C++ client library of the relight server.
//
// Connects (address, optional bearer token, optional TLS), uploads a scene
// from memory in chunks, watches its progress, lists/gets/deletes scenes,
// relights (unary and streaming), fetches patches, and reads and edits a
// scene's luminaire layout and its calculation objects. Errors are relight::Status values carrying
// the server's code and message.
//
// Thread safety: a Client may be used from many threads at once (gRPC
// channels and stubs are thread-safe). A RelightStream is not: one thread
// writes and reads it (or one writer and one reader thread).
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "relight/v1/relight.grpc.pb.h"
#include "server/common/status.h"

namespace relight::client {

// A scene as the wire carries it: see relight.proto (SceneChunk) for layout.
struct SceneData {
  std::vector<v1::Surface> surfaces;
  std::vector<float> vertices;  // x y z per vertex, metres
  std::vector<uint32_t> faces;  // surface, v0, v1, v2, v3 (0xFFFFFFFF: triangle)
  static constexpr uint32_t kTriangle = 0xFFFFFFFFu;
};

struct ConnectOptions {
  std::string address = "127.0.0.1:50051";
  std::string token;  // sent as "authorization: Bearer <token>" if set
  bool tls = false;
  std::string root_cert_pem;    // TLS: trusted roots ("" = system roots)
  std::string tls_server_name;  // TLS: expected server name override ("" = host)
};

struct UploadOptions {
  std::string name;
  v1::MeshingOptions meshing;
  v1::QualityOptions quality;
  std::size_t chunk_bytes = 1 << 20;  // payload per SceneChunk
};

// The meshed patches of a READY scene, assembled from GetPatches' chunks
// (see PatchChunk in relight.proto for the layout of each array).
struct Patches {
  int num_patches = 0;
  std::vector<float> corners;              // 12 per patch (4 x xyz; a triangle repeats its 3rd)
  std::vector<float> normals;              // 3 per patch, unit length
  std::vector<float> centroids;            // 3 per patch
  std::vector<float> areas_m2;             // 1 per patch
  std::vector<uint32_t> surface_ids;       // 1 per patch, index into surface_names
  std::vector<std::string> surface_names;  // by surface id
  std::vector<float> vertex_positions;     // xyz per vertex of the vertex map
  std::vector<uint32_t> patch_vertices;    // 4 per patch (a triangle repeats its 3rd)

  int num_vertices() const { return static_cast<int>(vertex_positions.size() / 3); }
  bool is_triangle(int p) const {
    const auto i = static_cast<std::size_t>(p) * 4;
    return patch_vertices[i + 2] == patch_vertices[i + 3];
  }
  const std::string& surface_name(int p) const {
    return surface_names[surface_ids[static_cast<std::size_t>(p)]];
  }
};

// Checks the arrays against each other and against the chunks' counts:
// DATA_LOSS naming the first inconsistency (a server bug or a damaged
// stream), so a client never draws garbage.
StatusOr<Patches> AssemblePatches(const std::vector<v1::PatchChunk>& chunks);

// The arguments of every channel Connect opens (the 64 MiB message limits;
// gRPC's HTTP/2 defaults otherwise): for code that opens its own channel to
// a relightd, or measures gRPC alone the way this library uses it
// (relight-load's echo_1 phase).
grpc::ChannelArguments ChannelArguments();

class RelightStream;

class Client {
 public:
  static std::unique_ptr<Client> Connect(const ConnectOptions& options);
  Client(std::shared_ptr<grpc::Channel> channel, std::string token);

  StatusOr<v1::UploadSceneResponse> Upload(const SceneData& scene, const UploadOptions& options);
  // Watches until READY (returns its status) or FAILED (FAILED_PRECONDITION
  // with the failure); `progress` sees every status update.
  StatusOr<v1::SceneStatus> WaitReady(
      const std::string& scene_id, const std::function<void(const v1::SceneStatus&)>& progress = {},
      std::chrono::seconds timeout = std::chrono::seconds(3600));
  StatusOr<v1::SceneStatus> GetScene(const std::string& scene_id);
  StatusOr<std::vector<v1::SceneStatus>> ListScenes();
  StatusOr<bool> DeleteScene(const std::string& scene_id);
  StatusOr<std::vector<v1::PatchChunk>> GetPatches(const std::string& scene_id);
  // GetPatches, then AssemblePatches.
  StatusOr<Patches> FetchPatches(const std::string& scene_id);
  // Unary relight; the server's error comes back as the Status.
  StatusOr<v1::RelightResponse> Solve(
      const v1::RelightRequest& request,
      std::chrono::milliseconds timeout = std::chrono::milliseconds(0));
  StatusOr<v1::ServerStats> GetServerStats();
  // Edits a READY scene's luminaire layout; returns the new layout once the
  // server serves it (the server's error otherwise: see UpdateLayout in
  // relight.proto). No deadline: a large new layout takes as long as its
  // direct-lighting passes.
  StatusOr<v1::LayoutStatus> UpdateLayout(const v1::UpdateLayoutRequest& request);
  // The scene's current layout (version 0 and no luminaires if it has none);
  // with include_photometry, each luminaire's file text too.
  StatusOr<v1::LayoutStatus> GetLayout(const std::string& scene_id,
                                       bool include_photometry = false);
  // Adds, replaces and removes a READY scene's calculation objects (points
  // and grids where illuminance is computed); returns them once the server
  // serves them (the server's error otherwise: see UpdateCalculations in
  // relight.proto). No deadline: a large new grid takes as long as its
  // point-to-patch gather.
  StatusOr<v1::CalculationsStatus> UpdateCalculations(const v1::UpdateCalculationsRequest& request);
  // The scene's calculation objects (none: an empty list); with
  // include_points, every point's position, normal, area and grid cell too.
  StatusOr<v1::CalculationsStatus> GetCalculations(const std::string& scene_id,
                                                   bool include_points = false);
  std::unique_ptr<RelightStream> OpenRelightStream();

  v1::Relight::Stub* stub() { return stub_.get(); }
  // Adds the token (if any) to a context.
  void Prepare(grpc::ClientContext* ctx) const;

 private:
  // One unary RPC: a prepared context (token, deadline if timeout > 0), the
  // call, the gRPC status as a relight Status.
  template <typename Request, typename Response>
  StatusOr<Response> Call(grpc::Status (v1::Relight::Stub::*method)(grpc::ClientContext*,
                                                                    const Request&, Response*),
                          const Request& request,
                          std::chrono::milliseconds timeout = std::chrono::milliseconds(0));

  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Relight::Stub> stub_;
  std::string token_;
};

// A bidirectional Relight stream. Write requests, Read responses (in request
// order); Close() half-closes and returns the final status.
class RelightStream {
 public:
  bool Write(const v1::RelightRequest& request);
  bool Read(v1::RelightResponse* response);
  Status Close();

 private:
  friend class Client;
  std::unique_ptr<grpc::ClientContext> ctx_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::RelightRequest, v1::RelightResponse>> stream_;
  bool writes_done_ = false;
};

// Radiosity of a response as n x 3 floats, whichever encoding it used.
std::vector<float> Radiosity(const v1::RelightResponse& response);

}  // namespace relight::client
