#include "server/service/relight_service.h"

#include <boost/asio/post.hpp>
#include <deque>
#include <fstream>
#include <map>
#include <utility>

#include "server/common/log.h"
#include "server/common/mutex.h"
#include "server/grpc_status/grpc_status.h"

namespace relight::service {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

uint64_t ResidentMemoryBytes() {
  std::ifstream statm("/proc/self/statm");
  uint64_t pages = 0, resident = 0;
  statm >> pages >> resident;
  return resident * 4096;
}

}  // namespace

Clock::time_point SteadyDeadline(const grpc::CallbackServerContext* ctx) {
  const auto d = ctx->deadline();
  if (d == std::chrono::system_clock::time_point::max()) return Clock::time_point::max();
  const auto left = d - std::chrono::system_clock::now();
  if (left > std::chrono::hours(24 * 365)) return Clock::time_point::max();
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(left);
}

RelightService::RelightService(const Options& options, SceneManager* manager, SolveBatcher* batcher,
                               storage::SceneStore* store)
    : options_(options),
      manager_(manager),
      batcher_(batcher),
      store_(store),
      control_(static_cast<std::size_t>(std::max(1, options.control_threads))) {}

RelightService::~RelightService() { Shutdown(); }

void RelightService::Shutdown() { control_.join(); }

Status RelightService::Authorize(const grpc::CallbackServerContext* ctx) const {
  if (options_.token.empty()) return OkStatus();
  const std::string want = "Bearer " + options_.token;
  const auto& md = ctx->client_metadata();
  auto it = md.find("authorization");
  if (it == md.end()) return Status(StatusCode::kUnauthenticated, "missing authorization metadata");
  const grpc::string_ref got = it->second;
  // Constant-time in the token: every byte is compared, and a length mismatch
  // still walks the expected string.
  unsigned char diff = got.size() == want.size() ? 0 : 1;
  for (std::size_t i = 0; i < want.size(); ++i) {
    const char g = i < got.size() ? got.data()[i] : 0;
    diff |= static_cast<unsigned char>(g ^ want[i]);
  }
  if (diff != 0) return Status(StatusCode::kUnauthenticated, "invalid bearer token");
  return OkStatus();
}

bool RelightService::RejectUnauthorized(grpc::CallbackServerContext* ctx,
                                        grpc::ServerUnaryReactor* reactor) const {
  Status s = Authorize(ctx);
  if (s.ok()) return false;
  reactor->Finish(ToGrpcStatus(s));
  return true;
}

// ------------------------------------------------------------ UploadScene --

class RelightService::UploadReactor : public grpc::ServerReadReactor<v1::UploadSceneRequest> {
 public:
  UploadReactor(RelightService* svc, grpc::CallbackServerContext* ctx,
                v1::UploadSceneResponse* response)
      : svc_(svc), ctx_(ctx), response_(response), assembler_(svc->options_.limits) {
    if (Status s = svc->Authorize(ctx); !s.ok()) {
      Finish(ToGrpcStatus(s));
      return;
    }
    StartRead(&message_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      if (ctx_->IsCancelled()) {  // a dropped upload is never submitted
        Finish(grpc::Status(grpc::StatusCode::CANCELLED, "upload cancelled by the client"));
        return;
      }
      // Client half-closed: the upload is complete. Validation, meshing and
      // the durable scene write run on the control pool.
      boost::asio::post(svc_->control_, [this] { Complete(); });
      return;
    }
    if (Status s = assembler_.OnMessage(message_); !s.ok()) {
      RELIGHT_LOG("upload rejected: %s", s.ToString().c_str());
      Finish(ToGrpcStatus(s));
      return;
    }
    message_.Clear();
    StartRead(&message_);
  }

  void OnDone() override { delete this; }

 private:
  void Complete() {
    StatusOr<UploadedScene> scene = assembler_.Finish();
    if (!scene.ok()) {
      RELIGHT_LOG("upload rejected: %s", scene.status().ToString().c_str());
      Finish(ToGrpcStatus(scene.status()));
      return;
    }
    StatusOr<SceneManager::SubmitResult> r = svc_->manager_->Submit(std::move(*scene));
    if (!r.ok()) {
      Finish(ToGrpcStatus(r.status()));
      return;
    }
    response_->set_scene_id(r->id);
    response_->set_state(r->state);
    response_->set_cache_hit(r->cache_hit);
    response_->set_num_patches(r->num_patches);
    Finish(grpc::Status::OK);
  }

  RelightService* svc_;
  grpc::CallbackServerContext* ctx_;
  v1::UploadSceneResponse* response_;
  v1::UploadSceneRequest message_;
  UploadAssembler assembler_;
};

grpc::ServerReadReactor<v1::UploadSceneRequest>* RelightService::UploadScene(
    grpc::CallbackServerContext* ctx, v1::UploadSceneResponse* response) {
  return new UploadReactor(this, ctx, response);
}

// ------------------------------------------------------------------ unary --

grpc::ServerUnaryReactor* RelightService::GetScene(grpc::CallbackServerContext* ctx,
                                                   const v1::GetSceneRequest* request,
                                                   v1::SceneStatus* response) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (RejectUnauthorized(ctx, reactor)) return reactor;
  StatusOr<v1::SceneStatus> st = manager_->Get(request->scene_id());
  if (st.ok()) *response = std::move(*st);
  reactor->Finish(ToGrpcStatus(st.status()));
  return reactor;
}

grpc::ServerUnaryReactor* RelightService::ListScenes(grpc::CallbackServerContext* ctx,
                                                     const v1::ListScenesRequest*,
                                                     v1::ListScenesResponse* response) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (RejectUnauthorized(ctx, reactor)) return reactor;
  for (v1::SceneStatus& s : manager_->List()) *response->add_scenes() = std::move(s);
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

grpc::ServerUnaryReactor* RelightService::DeleteScene(grpc::CallbackServerContext* ctx,
                                                      const v1::DeleteSceneRequest* request,
                                                      v1::DeleteSceneResponse* response) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (RejectUnauthorized(ctx, reactor)) return reactor;
  const std::string id = request->scene_id();
  boost::asio::post(control_, [this, id, reactor, response] {
    StatusOr<bool> existed = manager_->Delete(id);
    if (existed.ok()) response->set_existed(*existed);
    reactor->Finish(ToGrpcStatus(existed.status()));
  });
  return reactor;
}

// Layout and calculation edits run direct passes, solves and gathers, and
// every one of these RPCs may load a factor: on the control pool, never on
// gRPC's threads.
grpc::ServerUnaryReactor* RelightService::UpdateLayout(grpc::CallbackServerContext* ctx,
                                                       const v1::UpdateLayoutRequest* request,
                                                       v1::LayoutStatus* response) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (RejectUnauthorized(ctx, reactor)) return reactor;
  boost::asio::post(control_, [this, request, reactor, response] {
    StatusOr<v1::LayoutStatus> status = manager_->UpdateLayout(*request);
    if (status.ok()) *response = std::move(*status);
    reactor->Finish(ToGrpcStatus(status.status()));
  });
  return reactor;
}

grpc::ServerUnaryReactor* RelightService::GetLayout(grpc::CallbackServerContext* ctx,
                                                    const v1::GetLayoutRequest* request,
                                                    v1::LayoutStatus* response) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (RejectUnauthorized(ctx, reactor)) return reactor;
  boost::asio::post(control_, [this, request, reactor, response] {
    StatusOr<v1::LayoutStatus> status =
        manager_->GetLayout(request->scene_id(), request->include_photometry());
    if (status.ok()) *response = std::move(*status);
    reactor->Finish(ToGrpcStatus(status.status()));
  });
  return reactor;
}

grpc::ServerUnaryReactor* RelightService::UpdateCalculations(
    grpc::CallbackServerContext* ctx, const v1::UpdateCalculationsRequest* request,
    v1::CalculationsStatus* response) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (RejectUnauthorized(ctx, reactor)) return reactor;
  boost::asio::post(control_, [this, request, reactor, response] {
    StatusOr<v1::CalculationsStatus> status = manager_->UpdateCalculations(*request);
    if (status.ok()) *response = std::move(*status);
    reactor->Finish(ToGrpcStatus(status.status()));
  });
  return reactor;
}

grpc::ServerUnaryReactor* RelightService::GetCalculations(grpc::CallbackServerContext* ctx,
                                                          const v1::GetCalculationsRequest* request,
                                                          v1::CalculationsStatus* response) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (RejectUnauthorized(ctx, reactor)) return reactor;
  boost::asio::post(control_, [this, request, reactor, response] {
    StatusOr<v1::CalculationsStatus> status =
        manager_->GetCalculations(request->scene_id(), request->include_points());
    if (status.ok()) *response = std::move(*status);
    reactor->Finish(ToGrpcStatus(status.status()));
  });
  return reactor;
}

grpc::ServerUnaryReactor* RelightService::GetServerStats(grpc::CallbackServerContext* ctx,
                                                         const v1::GetServerStatsRequest*,
                                                         v1::ServerStats* r) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (RejectUnauthorized(ctx, reactor)) return reactor;
  const SceneManager::Stats m = manager_->stats();
  const SolveBatcher::Stats b = batcher_->stats();
  r->set_uploads(m.uploads);
  r->set_cache_hits(m.cache_hits);
  r->set_cache_misses(m.cache_misses);
  r->set_factorizations(m.factorizations);
  r->set_factorizations_failed(m.factorizations_failed);
  r->set_relight_requests(relight_requests_.load());
  r->set_relight_errors(relight_errors_.load());
  r->set_solve_batches(b.batches);
  r->set_mean_batch_size(b.batches > 0 ? double(b.requests) / double(b.batches) : 0.0);
  r->set_max_batch_size(static_cast<uint32_t>(b.max_batch));
  r->set_deadline_dropped(b.deadline_dropped);
  r->set_group_fast_path(group_fast_path_.load());
  const LatencyRecorder::Summary lat = latency_.Summarize();
  r->mutable_relight_latency()->set_count(lat.count);
  r->mutable_relight_latency()->set_p50_ms(lat.p50_ms);
  r->mutable_relight_latency()->set_p99_ms(lat.p99_ms);
  r->mutable_relight_latency()->set_max_ms(lat.max_ms);
  r->set_queued_jobs(m.queued_jobs);
  r->set_running_jobs(m.running_jobs);
  r->set_pending_solves(static_cast<uint32_t>(b.pending));
  r->set_resident_scenes(m.resident_scenes);
  r->set_resident_factor_bytes(m.resident_bytes);
  r->set_resident_memory_bytes(ResidentMemoryBytes());
  StatusOr<int64_t> store_bytes = store_->TotalBytes();
  r->set_store_bytes(store_bytes.ok() ? static_cast<uint64_t>(*store_bytes) : 0);
  r->set_uptime_s(std::chrono::duration<double>(Clock::now() - started_).count());
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

// ------------------------------------------------------------- WatchScene --

class RelightService::WatchReactor : public grpc::ServerWriteReactor<v1::SceneStatus> {
 public:
  WatchReactor(RelightService* svc, grpc::CallbackServerContext* ctx, const std::string& id)
      : svc_(svc), link_(std::make_shared<Link>()) {
    {
      MutexLock lock(&link_->mu);  // no other thread has the link yet
      link_->reactor = this;
    }
    if (Status s = svc->Authorize(ctx); !s.ok()) {
      Finish(ToGrpcStatus(s));
      return;
    }
    std::shared_ptr<Link> link = link_;
    StatusOr<uint64_t> token = svc->manager_->Subscribe(id, [link](const v1::SceneStatus& st) {
      MutexLock lock(&link->mu);
      if (link->reactor != nullptr) link->reactor->Push(st);
    });
    if (!token.ok()) {
      Finish(ToGrpcStatus(token.status()));
      return;
    }
    MutexLock lock(&mu_);
    token_ = *token;
  }

  // REQUIRES: link_->mu held (so the reactor is alive). Not annotated: the
  // caller holds it through its own pointer to the link, which the analysis
  // cannot equate with link_.
  void Push(const v1::SceneStatus& st) EXCLUDES(mu_) {
    MutexLock lock(&mu_);
    if (finished_) return;
    next_ = st;
    have_next_ = true;
    WriteLocked();
  }

  void OnWriteDone(bool ok) override {
    MutexLock lock(&mu_);
    writing_ = false;
    if (!ok) {
      FinishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
      return;
    }
    if (current_.state() == v1::READY || current_.state() == v1::FAILED) {
      FinishLocked(grpc::Status::OK);
      return;
    }
    WriteLocked();
  }

  void OnCancel() override {
    MutexLock lock(&mu_);
    FinishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "watch cancelled"));
  }

  void OnDone() override {
    {
      MutexLock lock(&link_->mu);
      link_->reactor = nullptr;
    }
    uint64_t token = 0;
    {
      MutexLock lock(&mu_);
      token = token_;
    }
    if (token != 0) svc_->manager_->Unsubscribe(token);
    delete this;
  }

 private:
  struct Link {
    Mutex mu;
    WatchReactor* reactor GUARDED_BY(mu) = nullptr;
  };

  void WriteLocked() REQUIRES(mu_) {
    if (writing_ || !have_next_ || finished_) return;
    current_ = next_;
    have_next_ = false;
    writing_ = true;
    StartWrite(&current_);
  }
  void FinishLocked(const grpc::Status& s) REQUIRES(mu_) {
    if (finished_) return;
    finished_ = true;
    Finish(s);
  }

  RelightService* svc_;
  std::shared_ptr<Link> link_;
  Mutex mu_;
  uint64_t token_ GUARDED_BY(mu_) = 0;
  v1::SceneStatus current_ GUARDED_BY(mu_);  // being written
  v1::SceneStatus next_ GUARDED_BY(mu_);     // latest not yet written
  bool have_next_ GUARDED_BY(mu_) = false;
  bool writing_ GUARDED_BY(mu_) = false;
  bool finished_ GUARDED_BY(mu_) = false;
};

grpc::ServerWriteReactor<v1::SceneStatus>* RelightService::WatchScene(
    grpc::CallbackServerContext* ctx, const v1::WatchSceneRequest* request) {
  return new WatchReactor(this, ctx, request->scene_id());
}

// ------------------------------------------------------------- GetPatches --

class RelightService::PatchesReactor : public grpc::ServerWriteReactor<v1::PatchChunk> {
 public:
  PatchesReactor(RelightService* svc, grpc::CallbackServerContext* ctx,
                 const v1::GetPatchesRequest& request)
      : svc_(svc) {
    if (Status s = svc->Authorize(ctx); !s.ok()) {
      Finish(ToGrpcStatus(s));
      return;
    }
    per_chunk_ =
        static_cast<int>(request.patches_per_chunk() > 0 ? request.patches_per_chunk()
                                                         : svc->options_.default_patches_per_chunk);
    const std::string id = request.scene_id();
    boost::asio::post(svc->control_, [this, id] {
      StatusOr<std::shared_ptr<const ServedScene>> scene = svc_->manager_->Acquire(id);
      if (!scene.ok()) {
        Finish(ToGrpcStatus(scene.status()));
        return;
      }
      scene_ = *scene;
      Next();
    });
  }

  void OnWriteDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
      return;
    }
    Next();
  }

  void OnDone() override { delete this; }

 private:
  void Next() {
    const int n = scene_->num_patches();
    if (next_ >= n) {
      Finish(grpc::Status::OK);
      return;
    }
    const int count = std::min(per_chunk_, n - next_);
    chunk_ = MakePatchChunk(*scene_, next_, count);
    next_ += count;
    StartWrite(&chunk_);
  }

  RelightService* svc_;
  std::shared_ptr<const ServedScene> scene_;
  int per_chunk_ = 4096;
  int next_ = 0;
  v1::PatchChunk chunk_;
};

grpc::ServerWriteReactor<v1::PatchChunk>* RelightService::GetPatches(
    grpc::CallbackServerContext* ctx, const v1::GetPatchesRequest* request) {
  return new PatchesReactor(this, ctx, *request);
}

// ---------------------------------------------------------------- relight --

// One relight request in flight. The request and the response live where the
// transport keeps them (the stream's slot, or gRPC's unary messages); the
// call points at both and owns what the answer needs meanwhile.
struct RelightService::Call {
  const v1::RelightRequest* request;
  v1::RelightResponse* response;
  Clock::time_point deadline;
  Clock::time_point received = Clock::now();
  Answered answered;
  std::shared_ptr<const ServedScene> scene;  // set once acquired
  SceneManager::Lighting lighting;           // the versions this call answers with
  RelightPlan plan;
  std::vector<float> scratch;  // the full radiosity when only a subset is sent
};

void RelightService::HandleRelight(const v1::RelightRequest* request, v1::RelightResponse* response,
                                   Clock::time_point deadline, Answered answered) {
  relight_requests_.fetch_add(1, std::memory_order_relaxed);
  auto call = std::make_shared<Call>(
      Call{request, response, deadline, Clock::now(), std::move(answered), nullptr, {}, {}, {}});
  call->scene = manager_->TryAcquireResident(request->scene_id());
  if (call->scene) {
    Answer(std::move(call));
    return;
  }
  // Not resident (or not READY): finding out may need the store.
  boost::asio::post(control_, [this, call = std::move(call)]() mutable {
    StatusOr<std::shared_ptr<const ServedScene>> scene =
        manager_->Acquire(call->request->scene_id());
    if (!scene.ok()) {
      Complete(*call, scene.status());
      return;
    }
    call->scene = std::move(*scene);
    Answer(std::move(call));
  });
}

void RelightService::Answer(std::shared_ptr<Call> call) {
  // The layout served now: an edit finishing meanwhile is seen by the next
  // request (RelightResponse.layout_version says which one answered).
  call->lighting = manager_->CurrentLighting(call->scene->id);
  StatusOr<RelightPlan> plan = PlanRelight(*call->scene, call->lighting.layout.get(),
                                           *call->request, call->lighting.calcs.get());
  if (!plan.ok()) {
    Complete(*call, plan.status());
    return;
  }
  call->plan = std::move(*plan);
  const ServedScene& scene = *call->scene;
  const std::span<float> radiosity =
      RadiosityOutput(call->plan, scene, call->response, &call->scratch);
  if (call->plan.path == RelightPlan::Path::kGroupResponses) {
    group_fast_path_.fetch_add(1, std::memory_order_relaxed);
    CombineGroupResponses(call->plan, scene, radiosity);
    call->response->set_path(v1::GROUP_RESPONSES);
    call->response->set_batch_size(1);
    Complete(*call, FinishRadiosity(call->plan, scene, radiosity, call->response));
    return;
  }
  // The batcher reads the emission where the plan found it and writes the
  // radiosity where RadiosityOutput put it; `call` keeps both alive.
  const std::span<const float> emission = call->plan.emission;
  batcher_->Submit(scene.system, emission, radiosity, call->deadline,
                   [this, call, radiosity](Status status, int batch_size) {
                     if (status.ok()) {
                       call->response->set_path(v1::TRIANGULAR_SOLVE);
                       call->response->set_batch_size(static_cast<uint32_t>(batch_size));
                       status =
                           FinishRadiosity(call->plan, *call->scene, radiosity, call->response);
                     }
                     Complete(*call, status);
                   });
}

void RelightService::Complete(Call& call, const Status& status) {
  v1::RelightResponse& response = *call.response;
  if (!status.ok()) {
    response.Clear();
    response.mutable_error()->set_code(static_cast<int32_t>(status.code()));
    response.mutable_error()->set_message(status.message());
    relight_errors_.fetch_add(1, std::memory_order_relaxed);
  }
  response.set_request_id(call.request->request_id());
  const double ms = MsSince(call.received);
  response.set_server_ms(ms);
  if (status.ok()) latency_.Record(ms);
  call.answered(status);
}

class RelightService::RelightReactor
    : public grpc::ServerBidiReactor<v1::RelightRequest, v1::RelightResponse> {
 public:
  RelightReactor(RelightService* svc, grpc::CallbackServerContext* ctx) : svc_(svc), ctx_(ctx) {
    if (Status s = svc->Authorize(ctx); !s.ok()) {
      MutexLock lock(&mu_);
      FinishLocked(ToGrpcStatus(s));
      return;
    }
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override EXCLUDES(mu_) {
    UniqueMutexLock lock(&mu_);
    if (!ok) {
      reads_done_ = true;
      MaybeFinishLocked();
      return;
    }
    const uint64_t seq = next_seq_++;
    // The slot (a map node: it stays put) keeps the request and receives the
    // response; responses leave in request order.
    Slot& slot = slots_[seq];
    slot.request.Swap(&request_);  // no copy: request_ is empty again for the next read
    ++refs_;
    const bool more = slots_.size() < static_cast<std::size_t>(kMaxInFlight);
    if (more) {
      StartRead(&request_);
    } else {
      read_paused_ = true;  // back-pressure: wait for writes
    }
    lock.Unlock();
    // Nothing but this request touches the slot until Answered marks it ready.
    svc_->HandleRelight(&slot.request, &slot.response, SteadyDeadline(ctx_),
                        [this, seq](const Status&) { Answered(seq); });
  }

  void OnWriteDone(bool ok) override {
    MutexLock lock(&mu_);
    writing_ = false;
    if (!ok) {
      FinishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
      return;
    }
    slots_.erase(slots_.begin());
    if (read_paused_ && !finished_ && slots_.size() < static_cast<std::size_t>(kMaxInFlight)) {
      read_paused_ = false;
      StartRead(&request_);
    }
    WriteLocked();
    MaybeFinishLocked();
  }

  void OnDone() override { Release(); }

 private:
  struct Slot {
    bool ready = false;  // guarded by mu_
    v1::RelightRequest request;
    v1::RelightResponse response;  // written by the request's answer, then read under mu_
  };

  // The request's answer (an error included) is in its slot's response.
  void Answered(uint64_t seq) {
    {
      MutexLock lock(&mu_);
      auto it = slots_.find(seq);
      if (it != slots_.end()) {
        it->second.ready = true;
        WriteLocked();
      }
    }
    Release();
  }

  void WriteLocked() REQUIRES(mu_) {
    if (writing_ || finished_ || slots_.empty()) return;
    Slot& first = slots_.begin()->second;
    if (!first.ready) return;
    current_ = std::move(first.response);
    writing_ = true;
    StartWrite(&current_);
  }
  void MaybeFinishLocked() REQUIRES(mu_) {
    if (reads_done_ && slots_.empty() && !writing_) FinishLocked(grpc::Status::OK);
  }
  void FinishLocked(const grpc::Status& s) REQUIRES(mu_) {
    if (finished_) return;
    finished_ = true;
    Finish(s);
  }
  // One reference for gRPC (dropped in OnDone) and one per request in
  // flight: the reactor is deleted when the last of them goes, never while a
  // solve can still write into a slot or call Answered.
  void Release() {
    bool last = false;
    {
      MutexLock lock(&mu_);
      last = --refs_ == 0;
    }
    if (last) delete this;
  }

  RelightService* svc_;
  grpc::CallbackServerContext* ctx_;
  Mutex mu_;
  v1::RelightRequest request_;  // read target; only touched between reads
  // The map is guarded; a slot's messages: see Slot.
  std::map<uint64_t, Slot> slots_ GUARDED_BY(mu_);
  uint64_t next_seq_ GUARDED_BY(mu_) = 0;
  v1::RelightResponse current_ GUARDED_BY(mu_);  // being written
  int refs_ GUARDED_BY(mu_) = 1;
  bool writing_ GUARDED_BY(mu_) = false;
  bool reads_done_ GUARDED_BY(mu_) = false;
  bool read_paused_ GUARDED_BY(mu_) = false;
  bool finished_ GUARDED_BY(mu_) = false;
};

grpc::ServerBidiReactor<v1::RelightRequest, v1::RelightResponse>* RelightService::Relight(
    grpc::CallbackServerContext* ctx) {
  return new RelightReactor(this, ctx);
}

grpc::ServerUnaryReactor* RelightService::Solve(grpc::CallbackServerContext* ctx,
                                                const v1::RelightRequest* request,
                                                v1::RelightResponse* response) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (RejectUnauthorized(ctx, reactor)) return reactor;
  // gRPC keeps *request and *response until Finish: the answer is written
  // straight into *response, and an error is the call's status.
  HandleRelight(request, response, SteadyDeadline(ctx),
                [reactor](const Status& status) { reactor->Finish(ToGrpcStatus(status)); });
  return reactor;
}

}  // namespace relight::service
