// RelightService: the gRPC handlers of relight.v1.Relight (callback API).
//
// Handlers are thin: decode, call SceneManager / SolveBatcher, map the
// Status (server/grpc_status/grpc_status.h), reply. Nothing slow runs on
// gRPC's threads: store I/O (finishing an upload, loading a non-resident
// factor, deleting) is posted to the service's own control pool, solves run
// on the batcher's workers.
//
// Relight requests, streamed or unary, take one path (HandleRelight):
// acquire the scene, PlanRelight (all validation), then the group responses
// or one batched solve, with the answer written into the transport's own
// response message (relight_plan.h says where the copies are not).
//
// Authentication: with a token configured, every RPC must carry the metadata
// `authorization: Bearer <token>`; others get UNAUTHENTICATED. The comparison
// is constant-time.
//
// Relight streams: every request gets exactly one response, in request order;
// a bad request is answered with ErrorStatus in its own response and the
// stream stays open. At most kMaxInFlight requests per stream are in flight:
// past that the stream stops reading until responses are written, so a
// client that never reads holds bounded server memory.
//
// Thread safety: all methods are called by gRPC from its threads. The
// service must outlive the grpc::Server it is registered with.
#pragma once

// clang-format off
#include <utility>  // before Boost.Asio: Boost 1.74 + g++ 12 in C++20 need it

#include <boost/asio/thread_pool.hpp>
// clang-format on

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>

#include "relight/v1/relight.grpc.pb.h"
#include "server/service/latency_recorder.h"
#include "server/service/relight_plan.h"
#include "server/service/scene_manager.h"
#include "server/service/solve_batcher.h"

namespace relight::service {

class RelightService final : public v1::Relight::CallbackService {
 public:
  static constexpr int kMaxInFlight = 32;

  struct Options {
    std::string token;        // "" = no authentication
    int control_threads = 2;  // store I/O off gRPC's threads
    uint32_t default_patches_per_chunk = 4096;
    UploadLimits limits;
  };

  // Not owned; must outlive the service.
  RelightService(const Options& options, SceneManager* manager, SolveBatcher* batcher,
                 storage::SceneStore* store);
  ~RelightService() override;

  // Waits for control-pool work to finish (after the server has shut down).
  void Shutdown();

  grpc::ServerReadReactor<v1::UploadSceneRequest>* UploadScene(
      grpc::CallbackServerContext* ctx, v1::UploadSceneResponse* response) override;
  grpc::ServerUnaryReactor* GetScene(grpc::CallbackServerContext* ctx,
                                     const v1::GetSceneRequest* request,
                                     v1::SceneStatus* response) override;
  grpc::ServerUnaryReactor* ListScenes(grpc::CallbackServerContext* ctx,
                                       const v1::ListScenesRequest* request,
                                       v1::ListScenesResponse* response) override;
  grpc::ServerUnaryReactor* DeleteScene(grpc::CallbackServerContext* ctx,
                                        const v1::DeleteSceneRequest* request,
                                        v1::DeleteSceneResponse* response) override;
  grpc::ServerWriteReactor<v1::SceneStatus>* WatchScene(
      grpc::CallbackServerContext* ctx, const v1::WatchSceneRequest* request) override;
  grpc::ServerWriteReactor<v1::PatchChunk>* GetPatches(
      grpc::CallbackServerContext* ctx, const v1::GetPatchesRequest* request) override;
  grpc::ServerBidiReactor<v1::RelightRequest, v1::RelightResponse>* Relight(
      grpc::CallbackServerContext* ctx) override;
  grpc::ServerUnaryReactor* Solve(grpc::CallbackServerContext* ctx,
                                  const v1::RelightRequest* request,
                                  v1::RelightResponse* response) override;
  grpc::ServerUnaryReactor* GetServerStats(grpc::CallbackServerContext* ctx,
                                           const v1::GetServerStatsRequest* request,
                                           v1::ServerStats* response) override;
  grpc::ServerUnaryReactor* UpdateLayout(grpc::CallbackServerContext* ctx,
                                         const v1::UpdateLayoutRequest* request,
                                         v1::LayoutStatus* response) override;
  grpc::ServerUnaryReactor* GetLayout(grpc::CallbackServerContext* ctx,
                                      const v1::GetLayoutRequest* request,
                                      v1::LayoutStatus* response) override;
  grpc::ServerUnaryReactor* UpdateCalculations(grpc::CallbackServerContext* ctx,
                                               const v1::UpdateCalculationsRequest* request,
                                               v1::CalculationsStatus* response) override;
  grpc::ServerUnaryReactor* GetCalculations(grpc::CallbackServerContext* ctx,
                                            const v1::GetCalculationsRequest* request,
                                            v1::CalculationsStatus* response) override;

  // OK when ctx carries the configured bearer token (or none is configured).
  Status Authorize(const grpc::CallbackServerContext* ctx) const;
  // For unary RPCs: finishes `reactor` with UNAUTHENTICATED and returns true
  // when Authorize fails.
  bool RejectUnauthorized(grpc::CallbackServerContext* ctx,
                          grpc::ServerUnaryReactor* reactor) const;

  // Answers one relight request, from either transport: writes the answer
  // into *response (on failure: only `error`, request_id and server_ms) and
  // then calls `answered` exactly once, from any thread, with the status.
  // REQUIRES: *request and *response stay valid, and are touched by nobody
  // else, until `answered` runs.
  using Answered = std::function<void(const Status&)>;
  void HandleRelight(const v1::RelightRequest* request, v1::RelightResponse* response,
                     std::chrono::steady_clock::time_point deadline, Answered answered);

  boost::asio::thread_pool& control_pool() { return control_; }
  SceneManager* manager() { return manager_; }
  const Options& options() const { return options_; }

 private:
  class UploadReactor;
  class WatchReactor;
  class PatchesReactor;
  class RelightReactor;

  struct Call;
  // Plans the call's request on its scene and answers it, by the group
  // responses here or through the batcher.
  void Answer(std::shared_ptr<Call> call);
  // Stamps the response (error, request_id, server_ms), counts it, and calls
  // the call's `answered`.
  void Complete(Call& call, const Status& status);

  const Options options_;
  SceneManager* const manager_;
  SolveBatcher* const batcher_;
  storage::SceneStore* const store_;
  boost::asio::thread_pool control_;
  const std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();

  std::atomic<uint64_t> relight_requests_{0}, relight_errors_{0}, group_fast_path_{0};
  LatencyRecorder latency_;
};

// Converts a gRPC deadline (system clock) to the steady clock the batcher uses.
std::chrono::steady_clock::time_point SteadyDeadline(const grpc::CallbackServerContext* ctx);

}  // namespace relight::service
