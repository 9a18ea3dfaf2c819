#include "server/service/scene_manager.h"

// clang-format off
#include <utility>  // before Boost.Asio (see scene_manager.h)

#include <boost/asio/post.hpp>
// clang-format on

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <optional>
#include <set>

#include "server/common/log.h"
#include "server/engine/content_hash.h"
#include "server/engine/form_factors.h"
#include "server/engine/parallel.h"

namespace relight::service {
namespace {

constexpr auto kNotifyEvery = std::chrono::milliseconds(100);

int64_t UnixMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double Seconds(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

// "energy balance (absorbed / emitted) 0.9987 0.9991 0.9985", or what
// stands in for it when no surface emits.
std::string EnergyBalanceText(const std::optional<std::array<double, 3>>& b) {
  if (!b) return "energy balance: no emitting surface";
  char text[96];
  std::snprintf(text, sizeof text, "energy balance (absorbed / emitted) %.4f %.4f %.4f", (*b)[0],
                (*b)[1], (*b)[2]);
  return text;
}

std::string SceneKey(const UploadedScene& s) {
  std::string id = engine::ContentHash(s.scene, s.mesh_options, s.form_factor_options);
  if (s.solver_options.scalar == engine::Scalar::kDouble) id += "-f64";
  return id;
}

// A READY scene with a stored factor is served as it was factored, even if
// the server's size limits were lowered since: loading it must not turn it
// into an error (only a recompute, RequeueFromStore, is held to today's
// limits). So the load path lifts the count limits; the geometric checks
// stay, they are what the factor was built on.
UploadLimits ServingLimits(UploadLimits limits) {
  constexpr int64_t kUnbounded = std::numeric_limits<int64_t>::max();
  limits.scene.max_vertices = kUnbounded;
  limits.scene.max_faces = kUnbounded;
  limits.scene.max_surfaces = kUnbounded;
  limits.scene.max_patches = kUnbounded;
  limits.max_upload_bytes = std::numeric_limits<uint64_t>::max();
  return limits;
}

// The memory defaults (0 in the options) from the machine's memory.
SceneManagerOptions WithMemoryDefaults(SceneManagerOptions o) {
  uint64_t memory = engine::PhysicalMemoryBytes();
  if (memory == 0) memory = uint64_t{16} << 30;  // unknown: assume a 16 GB machine
  if (o.memory_budget_bytes == 0) o.memory_budget_bytes = memory / 2;
  if (o.job_memory_bytes == 0) o.job_memory_bytes = memory / 100 * 85;
  return o;
}

engine::Scalar ScalarOf(const UploadedScene& s) { return s.solver_options.scalar; }

// A job's GEMM rate is measured (a few tens of milliseconds) only when its
// factorization is predicted to take seconds; smaller jobs use the prior.
constexpr double kMeasureGemmAboveFlops = 1e11;
// Rates learned from jobs shorter than this are noise.
constexpr double kLearnFromStageS = 0.5;

}  // namespace

SceneManager::SceneManager(const SceneManagerOptions& options, storage::SceneStore* store)
    : options_(WithMemoryDefaults(options)),
      store_(store),
      pool_(static_cast<std::size_t>(std::max(1, options.factor_workers))) {
  for (engine::Scalar s : {engine::Scalar::kFloat, engine::Scalar::kDouble}) {
    rates_[static_cast<int>(s)] = engine::MachineRates::Prior(engine::HardwareThreads(), s);
  }
}

engine::SceneLimits SceneManager::MeshLimits(const UploadedScene& scene) const {
  engine::SceneLimits limits = options_.limits.scene;
  std::vector<engine::Rgb> rho;
  bool reflects = false;
  for (const engine::Surface& surf : scene.scene.surfaces) {
    rho.push_back(surf.reflectance);
    for (float r : surf.reflectance) reflects = reflects || r > 0;
  }
  // A scene black everywhere has no coupling and no factor; it is held to
  // the one-channel count, which bounds what its mesh may cost.
  const int channels =
      reflects ? static_cast<int>(engine::GroupChannels(rho).representative.size()) : 1;
  const engine::Scalar scalar = ScalarOf(scene);
  const int64_t fits = engine::MaxPatchesWithin(options_.job_memory_bytes, channels, scalar);
  if (limits.max_patches == 0 || fits < limits.max_patches) {
    const int per_pair = 4 + channels * (scalar == engine::Scalar::kFloat ? 4 : 8);
    limits.max_patches = fits;
    limits.max_patches_reason = "the most this server's job memory budget of " +
                                engine::GigabytesText(options_.job_memory_bytes) + " holds for " +
                                std::to_string(channels) + " distinct reflectance channel(s) in " +
                                std::string(engine::ScalarName(scalar)) +
                                ": the coupling and the factors take " + std::to_string(per_pair) +
                                " bytes per patch pair; --job-memory-mb sets the budget";
  }
  return limits;
}

engine::MachineRates SceneManager::RatesFor(const engine::JobShape& shape) {
  const int k = static_cast<int>(shape.scalar);
  double flops = 0;
  for (int64_t order : shape.factor_orders) flops += engine::CholeskyFlops(order);
  {
    MutexLock lock(&mu_);
    if (gemm_measured_[k] || flops < kMeasureGemmAboveFlops) return rates_[k];
  }
  // Outside the lock: BLAS on every thread for a moment (this job's own
  // thread is about to use them all anyway). Best of 5 (about 0.4 s): a
  // shared host's momentary load halved a best of 2 once, and the ETA's
  // factorization part with it.
  const double gflops = engine::MeasureGemmGflops(shape.scalar, 1536, 5);
  MutexLock lock(&mu_);
  if (!gemm_measured_[k]) {
    gemm_measured_[k] = true;
    rates_[k].gemm_gflops = gflops;
    RELIGHT_LOG("%s GEMM measured at %.1f GFLOP/s for the factorization time model",
                std::string(engine::ScalarName(shape.scalar)).c_str(), gflops);
  }
  return rates_[k];
}

void SceneManager::LearnRates(const Job& job, double finishing_s) {
  MutexLock lock(&mu_);
  engine::MachineRates& r = rates_[static_cast<int>(job.shape.scalar)];
  const double n = static_cast<double>(job.shape.num_patches);
  if (job.form_factors_s > kLearnFromStageS) {
    r.pairs_per_s = n * (n - 1) / 2 / job.form_factors_s;
  }
  const engine::StagePrediction predicted = engine::PredictStages(job.shape, r);
  // Halfway (geometrically) to what this job measured: one odd job (a busy
  // host) does not throw the next one's ETA far off.
  if (job.factoring_s > kLearnFromStageS && predicted.factoring_s() > 0) {
    r.factor_correction *= std::sqrt(predicted.factoring_s() / job.factoring_s);
  }
  if (finishing_s > kLearnFromStageS && predicted.finishing_s > 0) {
    r.finish_bytes_per_s *= std::sqrt(predicted.finishing_s / finishing_s);
  }
}

StatusOr<std::unique_ptr<SceneManager>> SceneManager::Create(const SceneManagerOptions& options,
                                                             storage::SceneStore* store) {
  std::unique_ptr<SceneManager> m(new SceneManager(options, store));
  const SceneManagerOptions& o = m->options_;
  RELIGHT_LOG(
      "memory: a factorization job may use %s (at most %lld patches with 3 float "
      "channels), resident scenes %s",
      engine::GigabytesText(o.job_memory_bytes).c_str(),
      static_cast<long long>(
          engine::MaxPatchesWithin(o.job_memory_bytes, 3, engine::Scalar::kFloat)),
      engine::GigabytesText(o.memory_budget_bytes).c_str());
  RELIGHT_RETURN_IF_ERROR(m->Restore());
  return m;
}

SceneManager::~SceneManager() { Shutdown(); }

void SceneManager::Shutdown() {
  {
    MutexLock lock(&mu_);
    if (shut_down_) return;
    shut_down_ = true;
    for (auto& [id, e] : entries_) {
      if (e.cancel) e.cancel->Cancel();
    }
  }
  pool_.join();
}

Status SceneManager::Restore() {
  RELIGHT_ASSIGN_OR_RETURN(std::vector<storage::SceneInfo> infos, store_->List());
  int ready = 0, requeued = 0;
  for (const storage::SceneInfo& info : infos) {
    if (info.has_factor) {
      MutexLock lock(&mu_);
      FillReadyFromStoreLocked(entries_[info.key], info);
      ++ready;
    } else {
      Status s = RequeueFromStore(info.key);
      if (!s.ok()) {
        RELIGHT_LOG("scene %s: stored source unusable, not restored: %s", info.key.c_str(),
                    s.ToString().c_str());
      } else {
        ++requeued;
      }
    }
  }
  RELIGHT_LOG("restored %d ready scene(s) from the cache, re-queued %d unfinished", ready,
              requeued);
  return OkStatus();
}

StatusOr<SceneManager::SubmitResult> SceneManager::Submit(UploadedScene scene) {
  const std::string id = SceneKey(scene);
  {
    MutexLock lock(&mu_);
    ++stats_.uploads;
    auto it = entries_.find(id);
    if (it != entries_.end() && it->second.state != v1::FAILED) {
      const Entry& e = it->second;
      const bool hit = e.state == v1::READY;
      if (hit) ++stats_.cache_hits;
      return SubmitResult{id, e.state, hit, e.num_patches};
    }
    if (it != entries_.end()) entries_.erase(it);  // a failed scene is retried
  }
  // A factor already in the store: READY now, loaded on first use.
  StatusOr<storage::SceneInfo> info = store_->Stat(id);
  if (info.ok() && info->has_factor) {
    MutexLock lock(&mu_);
    Entry& e = entries_[id];
    FillReadyFromStoreLocked(e, *info);
    e.name = scene.name;  // this upload's name, which the store learns on the next PutScene
    e.num_surfaces = static_cast<uint32_t>(scene.scene.surfaces.size());
    ++stats_.cache_hits;
    RELIGHT_LOG("scene %s (%s): upload is a cache hit (stored factor)", id.c_str(),
                scene.name.c_str());
    return SubmitResult{id, v1::READY, true, e.num_patches};
  }
  if (!info.ok() && info.status().code() != StatusCode::kNotFound) return info.status();

  RELIGHT_ASSIGN_OR_RETURN(engine::Mesh mesh,
                           engine::MeshScene(scene.scene, scene.mesh_options, MeshLimits(scene)));
  if (!info.ok()) {  // acknowledged uploads are durable before the reply
    if (Status s = record::PutScene(*store_, id, scene, mesh);
        !s.ok()) {  // e.g. disk full: refused, not registered
      RELIGHT_LOG("scene %s (%s): upload refused, cannot store it: %s", id.c_str(),
                  scene.name.c_str(), s.ToString().c_str());
      return s.WithContext("cannot store the uploaded scene");
    }
  }
  MutexLock lock(&mu_);
  if (auto it = entries_.find(id); it != entries_.end()) {  // a concurrent upload won
    return SubmitResult{id, it->second.state, it->second.state == v1::READY,
                        it->second.num_patches};
  }
  Entry& e = entries_[id];
  e.id = id;
  e.name = scene.name;
  e.num_patches = static_cast<uint32_t>(mesh.num_patches());
  e.num_surfaces = static_cast<uint32_t>(scene.scene.surfaces.size());
  e.created_unix_ms = UnixMs();
  const uint32_t patches = e.num_patches;
  Job job{id, std::move(scene), std::move(mesh), nullptr};
  if (Status s = EnqueueLocked(e, std::move(job)); !s.ok()) {
    entries_.erase(id);
    return s;
  }
  ++stats_.cache_misses;
  RELIGHT_LOG("scene %s (%s): uploaded, %u patches, queued", id.c_str(), e.name.c_str(), patches);
  return SubmitResult{id, v1::QUEUED, false, patches};
}

Status SceneManager::EnqueueLocked(Entry& e, Job job) {
  if (shut_down_) return UnavailableError("server is shutting down");
  if (stats_.queued_jobs + stats_.running_jobs >= static_cast<uint32_t>(options_.max_queued_jobs)) {
    return ResourceExhaustedError("factorization queue is full (" +
                                  std::to_string(options_.max_queued_jobs) + " jobs)");
  }
  e.state = v1::QUEUED;
  e.progress = 0;
  e.failure.clear();
  e.enqueued = Clock::now();
  e.cancel = std::make_shared<engine::CancellationToken>();
  job.cancel = e.cancel;
  ++stats_.queued_jobs;
  auto shared = std::make_shared<Job>(std::move(job));
  boost::asio::post(pool_, [this, shared] { RunJob(std::move(*shared)); });
  return OkStatus();
}

void SceneManager::RunJob(Job job) {
  {
    MutexLock lock(&mu_);
    --stats_.queued_jobs;
    ++stats_.running_jobs;
  }
  std::shared_ptr<const ServedScene> served;
  bool counted = false;
  Status status = job.cancel->cancelled() ? CancelledError("cancelled before it started")
                                          : RunPipeline(job, &served);
  if (status.ok()) {
    std::vector<record::EmitterResponse> responses;
    for (std::size_t g = 0; g < served->group_names.size(); ++g) {
      responses.push_back({served->group_names[g], served->group_responses[g]});
    }
    Status stored = record::PutFactor(*store_, job.id, *served->system, responses);
    if (!stored.ok()) {
      // Still servable from memory; a restart will recompute it.
      RELIGHT_LOG("scene %s: factor not cached: %s", job.id.c_str(), stored.ToString().c_str());
    }
    // A scene refactored from the store (its factor was unusable) keeps the
    // layout stored with it.
    LoadLayoutIfNeeded(*served);
    if (served->system->num_patches() > 0 && !job.shape.factor_orders.empty()) {
      LearnRates(job, Seconds(Clock::now() - job.factored));
    }
    const uint64_t bytes = record::ResidentFactorBytes(*served->system);
    // Counters change in the same critical section as the state, so whoever
    // sees READY also sees the factorization counted.
    counted = Update(
        job.id,
        [&](Entry& e) {
          mu_.AssertHeld();  // Update runs this under mu_
          e.state = v1::READY;
          e.progress = 1;
          e.served = served;
          e.energy_balance = served->energy_balance;
          e.factor_stored = stored.ok();
          e.factor_bytes = bytes;
          e.groups = served->group_names;
          e.last_used = ++lru_tick_;
          e.timings.set_total_s(Seconds(Clock::now() - e.enqueued));
          --stats_.running_jobs;
          ++stats_.factorizations;
          EvictLocked(job.id);
        },
        true);
    const engine::AssemblyReport& r = served->system->report();
    const StatusOr<v1::SceneStatus> now = Get(job.id);
    const v1::StageTimings t = now.ok() ? now->timings() : v1::StageTimings();
    RELIGHT_LOG("scene %s: READY, %d patches; form factors %.2f s, factoring %.2f s; %s; %s",
                job.id.c_str(), served->num_patches(), t.form_factors_s(), t.factoring_s(),
                r.ToString().c_str(), EnergyBalanceText(served->energy_balance).c_str());
  } else {
    counted = Update(
        job.id,
        [&](Entry& e) {
          mu_.AssertHeld();  // Update runs this under mu_
          e.state = v1::FAILED;
          e.failure = status.ToString();
          e.cancel.reset();
          --stats_.running_jobs;
          if (status.code() != StatusCode::kCancelled) ++stats_.factorizations_failed;
        },
        true);
    RELIGHT_LOG("scene %s: FAILED: %s", job.id.c_str(), status.ToString().c_str());
  }
  if (!counted) {  // the scene was deleted meanwhile
    MutexLock lock(&mu_);
    --stats_.running_jobs;
  }
}

Status SceneManager::RunPipeline(Job& job, std::shared_ptr<const ServedScene>* out) {
  const std::string& id = job.id;
  const int n = job.mesh.num_patches();
  std::vector<double> area(static_cast<std::size_t>(n));
  std::vector<engine::Rgb> rho(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const engine::Patch& p = job.mesh.patches[static_cast<std::size_t>(i)];
    area[static_cast<std::size_t>(i)] = p.area_m2;
    rho[static_cast<std::size_t>(i)] =
        job.scene.scene.surfaces[static_cast<std::size_t>(p.surface)].reflectance;
  }
  // A scene black everywhere (the direct-only validation rooms of lighting
  // standards) reflects nothing: no form factors, no factor; its luminaires
  // still give every patch its direct illuminance.
  bool reflects = false;
  for (const engine::Surface& surf : job.scene.scene.surfaces) {
    for (float r : surf.reflectance) reflects = reflects || r > 0;
  }
  // The time model of this job (the ETA) and room for its peak memory.
  job.shape = engine::ShapeOf(rho, job.scene.solver_options.scalar);
  const engine::JobShape& shape = job.shape;
  engine::StagePrediction prediction = engine::PredictStages(shape, RatesFor(shape));
  if (!reflects) prediction = {};
  {
    MutexLock lock(&mu_);
    const uint64_t peak = engine::PeakBytes(shape).total();
    EvictLocked("", options_.job_memory_bytes > peak ? options_.job_memory_bytes - peak : 0);
  }

  // The ETA's stages; `state` is what clients see (kFinishing is FACTORING).
  auto stage = [&](engine::JobStage job_stage, v1::SceneState state) {
    const Clock::time_point now = Clock::now();
    Update(
        id,
        [&](Entry& e) {
          if (e.state == v1::QUEUED) {
            e.timings.set_queued_s(Seconds(now - e.enqueued));
            e.job_started = now;
          } else if (e.state == v1::FORM_FACTORS && state != v1::FORM_FACTORS) {
            e.timings.set_form_factors_s(Seconds(now - e.stage_started));
          }
          if (e.state != state) e.stage_started = now;
          e.state = state;
          e.prediction = prediction;
          e.job_stage = job_stage;
          e.job_stage_started = now;
          e.stage_fraction = 0;
          e.first_fraction = 0;
          e.progress = std::max(e.progress, JobProgress(e, now));
        },
        true);
    return now;
  };
  auto stage_hooks = [&] {
    engine::JobHooks hooks;
    hooks.cancel = job.cancel.get();
    // The stage's first report is sent at once (watchers see the work
    // begin, and the ETA switch from the prediction to the stage's pace);
    // later ones at most every kNotifyEvery.
    hooks.progress = [this, &id, first = true](double f) mutable {
      const bool force = first && f > 0;
      if (force) first = false;
      Update(
          id,
          [&](Entry& e) {
            const Clock::time_point now = Clock::now();
            if (e.stage_fraction == 0 && f > 0) {
              e.first_fraction = f;
              e.first_report = now;
            }
            e.stage_fraction = f;
            e.progress = std::max(e.progress, JobProgress(e, now));
          },
          force);
    };
    return hooks;
  };

  const Clock::time_point ff_start = stage(engine::JobStage::kFormFactors, v1::FORM_FACTORS);
  engine::FormFactorStats ff_stats;
  engine::SymmetricCoupling coupling;
  if (reflects) {
    RELIGHT_ASSIGN_OR_RETURN(
        coupling, engine::ComputeCoupling(job.scene.scene, job.mesh, job.scene.form_factor_options,
                                          stage_hooks(), &ff_stats));
  }
  const Clock::time_point t0 = stage(engine::JobStage::kFactoring, v1::FACTORING);
  job.form_factors_s = Seconds(t0 - ff_start);
  // G is freed as soon as the last channel is assembled, so the last
  // factorization and everything after it run without it.
  engine::RadiosityInput input{area, rho, reflects ? &coupling : nullptr};
  input.coupling_done = [&coupling] { coupling = engine::SymmetricCoupling(); };
  RELIGHT_ASSIGN_OR_RETURN(
      engine::RadiositySystem system,
      engine::RadiositySystem::Build(input, job.scene.solver_options, stage_hooks()));
  coupling = engine::SymmetricCoupling();  // (already, unless nothing reflects)
  job.factored = stage(engine::JobStage::kFinishing, v1::FACTORING);
  job.factoring_s = Seconds(job.factored - t0);

  RELIGHT_ASSIGN_OR_RETURN(
      std::shared_ptr<const ServedScene> served,
      BuildServedScene(id, job.scene.name, job.scene.scene.surfaces, std::move(job.mesh),
                       std::make_shared<const engine::RadiositySystem>(std::move(system)),
                       /*stored_responses=*/std::nullopt));
  Update(
      id, [&](Entry& e) { e.timings.set_factoring_s(Seconds(Clock::now() - t0)); }, false);
  *out = std::move(served);
  return OkStatus();
}

StatusOr<v1::SceneStatus> SceneManager::Get(const std::string& id) const {
  MutexLock lock(&mu_);
  auto it = entries_.find(id);
  if (it == entries_.end()) return NotFoundError("unknown scene " + id);
  return ToStatus(it->second);
}

std::vector<v1::SceneStatus> SceneManager::List() const {
  MutexLock lock(&mu_);
  std::vector<v1::SceneStatus> out;
  for (const auto& [id, e] : entries_) out.push_back(ToStatus(e));
  return out;
}

StatusOr<bool> SceneManager::Delete(const std::string& id) {
  std::map<uint64_t, Watcher> watchers;
  bool existed = false;
  {
    MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it != entries_.end()) {
      existed = true;
      if (it->second.cancel) it->second.cancel->Cancel();
      watchers = std::move(it->second.watchers);
      for (const auto& [token, fn] : watchers) token_scene_.erase(token);
      entries_.erase(it);
      layout_locks_.erase(id);  // an edit holding it keeps its own reference
    }
  }
  Status s = store_->Delete(id);
  if (!s.ok() && s.code() != StatusCode::kNotFound) return s;
  existed = existed || s.ok();
  v1::SceneStatus gone;
  gone.set_scene_id(id);
  gone.set_state(v1::FAILED);
  gone.set_failure("CANCELLED: scene deleted");
  for (auto& [token, fn] : watchers) fn(gone);
  if (existed) RELIGHT_LOG("scene %s: deleted", id.c_str());
  return existed;
}

std::shared_ptr<const ServedScene> SceneManager::TryAcquireResident(const std::string& id) {
  MutexLock lock(&mu_);
  auto it = entries_.find(id);
  if (it == entries_.end() || it->second.state != v1::READY || !it->second.served) return nullptr;
  it->second.last_used = ++lru_tick_;
  return it->second.served;
}

StatusOr<std::shared_ptr<const ServedScene>> SceneManager::Acquire(const std::string& id) {
  {
    MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it == entries_.end()) return NotFoundError("unknown scene " + id);
    Entry& e = it->second;
    if (e.state != v1::READY) {
      return FailedPreconditionError("scene " + id + " is " + v1::SceneState_Name(e.state) +
                                     (e.state == v1::FAILED ? " (" + e.failure + ")" : ""));
    }
    if (e.served) {
      e.last_used = ++lru_tick_;
      return e.served;
    }
  }
  return LoadFromStore(id);
}

StatusOr<std::shared_ptr<const ServedScene>> SceneManager::LoadFromStore(const std::string& id) {
  StatusOr<record::StoredSceneRecord> stored =
      record::GetScene(*store_, id, ServingLimits(options_.limits));
  if (!stored.ok()) {
    const StatusCode code = stored.status().code();
    if (code != StatusCode::kNotFound && code != StatusCode::kDataLoss) return stored.status();
    // Gone or unusable (the store dropped it): only a new upload can help.
    MutexLock lock(&mu_);
    entries_.erase(id);
    return NotFoundError("scene " + id + " is no longer usable (" + stored.status().ToString() +
                         "); upload it again");
  }
  StatusOr<record::StoredFactor> factor = record::GetFactor(*store_, id);
  if (!factor.ok()) {
    if (factor.status().code() == StatusCode::kResourceExhausted) return factor.status();
    RELIGHT_LOG("scene %s: stored factor unusable (%s): recomputing", id.c_str(),
                factor.status().ToString().c_str());
    Status requeued = RequeueFromStore(id);
    return FailedPreconditionError("scene " + id + " is QUEUED: its stored factor was unusable (" +
                                   factor.status().ToString() + ") and is being recomputed" +
                                   (requeued.ok() ? "" : " failed: " + requeued.ToString()));
  }
  RELIGHT_ASSIGN_OR_RETURN(
      std::shared_ptr<const ServedScene> served,
      BuildServedScene(id, stored->scene.name, std::move(stored->scene.scene.surfaces),
                       std::move(stored->mesh),
                       std::make_shared<const engine::RadiositySystem>(std::move(factor->system)),
                       std::move(factor->responses)));
  LoadLayoutIfNeeded(*served);
  MutexLock lock(&mu_);
  auto it = entries_.find(id);
  if (it == entries_.end()) return NotFoundError("scene " + id + " was deleted");
  Entry& e = it->second;
  if (!e.served) e.served = served;  // a concurrent load may have won
  e.energy_balance = e.served->energy_balance;
  e.groups = served->group_names;
  e.num_surfaces = static_cast<uint32_t>(served->surfaces.size());
  e.last_used = ++lru_tick_;
  EvictLocked(id);
  return e.served;
}

Status SceneManager::RequeueFromStore(const std::string& id) {
  RELIGHT_ASSIGN_OR_RETURN(record::StoredSceneRecord stored,
                           record::GetScene(*store_, id, options_.limits));
  MutexLock lock(&mu_);
  Entry& e = entries_[id];
  e.id = id;
  e.name = stored.scene.name;
  e.served.reset();
  e.factor_stored = false;
  e.num_patches = static_cast<uint32_t>(stored.mesh.num_patches());
  e.num_surfaces = static_cast<uint32_t>(stored.scene.scene.surfaces.size());
  if (e.created_unix_ms == 0) e.created_unix_ms = stored.info.created_unix_ms;
  return EnqueueLocked(e, Job{id, std::move(stored.scene), std::move(stored.mesh), nullptr});
}

void SceneManager::FillReadyFromStoreLocked(Entry& e, const storage::SceneInfo& info) {
  e.id = info.key;
  e.name = info.name;
  e.state = v1::READY;
  e.progress = 1;
  e.num_patches = static_cast<uint32_t>(info.num_patches);
  e.created_unix_ms = info.created_unix_ms;
  e.factor_bytes = static_cast<uint64_t>(info.factor_bytes);
  e.factor_stored = true;
  const storage::ResourceInfo* layout = storage::FindResource(info, record::kLayoutResource);
  e.layout_version = layout != nullptr ? layout->summary.version : 0;
}

void SceneManager::EvictLocked(const std::string& keep) {
  EvictLocked(keep, options_.memory_budget_bytes);
}

void SceneManager::EvictLocked(const std::string& keep, uint64_t budget) {
  // Layouts and calculation objects stay in memory (needed to answer as
  // soon as the factor is back), but count against the budget, so factors
  // make room for them.
  uint64_t resident = 0;
  for (const auto& [id, e] : entries_) {
    if (e.served) resident += e.served->resident_bytes();
    if (e.layout) resident += e.layout->resident_bytes();
    if (e.calcs) resident += e.calcs->resident_bytes();
  }
  while (resident > budget) {
    Entry* victim = nullptr;
    for (auto& [id, e] : entries_) {
      if (!e.served || id == keep || !e.factor_stored) continue;  // unstored factors stay
      if (victim == nullptr || e.last_used < victim->last_used) victim = &e;
    }
    if (victim == nullptr) break;
    resident -= victim->served->resident_bytes();
    RELIGHT_LOG("scene %s: evicted from memory (budget %llu bytes)", victim->id.c_str(),
                static_cast<unsigned long long>(budget));
    victim->served.reset();
  }
}

void SceneManager::LoadLayoutIfNeeded(const ServedScene& scene) {
  {
    MutexLock lock(&mu_);
    auto it = entries_.find(scene.id);
    if (it == entries_.end() || it->second.layout_loaded) return;
  }
  std::shared_ptr<ServedLayout> layout;
  StatusOr<record::StoredLayout> stored = record::GetLayout(*store_, scene.id, scene.num_patches());
  if (stored.ok()) {
    layout = std::make_shared<ServedLayout>();
    layout->version = stored->version;
    for (std::size_t k = 0; k < stored->luminaires.size(); ++k) {
      record::StoredLuminaire& sl = stored->luminaires[k];
      StatusOr<ServedLuminaire> l =
          ResolveLuminaire(sl.spec, static_cast<int>(k), options_.layout_limits);
      if (!l.ok()) {
        // This codec wrote it, so a parser that became stricter: serve an
        // empty layout at the stored version (the next edit is version + 1
        // and replaces it, and clients see the version they expect); the
        // stored one stays until then.
        RELIGHT_LOG(
            "scene %s: stored layout v%llu has a luminaire this server refuses, serving "
            "it empty until the next edit: %s",
            scene.id.c_str(), static_cast<unsigned long long>(stored->version),
            l.status().ToString().c_str());
        layout->luminaires.clear();
        break;
      }
      l->response = MakeLuminaireResponse(scene, std::move(sl.direct), std::move(sl.radiosity));
      layout->luminaires.push_back(std::move(*l));
    }
    {
      std::sort(layout->luminaires.begin(), layout->luminaires.end(),
                [](const ServedLuminaire& a, const ServedLuminaire& b) {
                  return a.spec.name() < b.spec.name();
                });
      DeriveCircuits(layout.get());
      RELIGHT_LOG("scene %s: layout v%llu loaded, %zu luminaire(s)", scene.id.c_str(),
                  static_cast<unsigned long long>(layout->version), layout->luminaires.size());
    }
  } else if (stored.status().code() != StatusCode::kNotFound) {
    RELIGHT_LOG("scene %s: stored layout unusable, served without one: %s", scene.id.c_str(),
                stored.status().ToString().c_str());
  }
  std::shared_ptr<const ServedCalculations> calcs = LoadCalculations(scene, layout.get());
  MutexLock lock(&mu_);
  auto it = entries_.find(scene.id);
  if (it == entries_.end() || it->second.layout_loaded) return;  // deleted, or an edit won
  Entry& e = it->second;
  e.layout_loaded = true;
  e.layout = std::move(layout);
  e.calcs = std::move(calcs);
  e.layout_version = e.layout ? e.layout->version : 0;
  e.num_luminaires = e.layout ? static_cast<uint32_t>(e.layout->luminaires.size()) : 0;
}

std::shared_ptr<const ServedCalculations> SceneManager::LoadCalculations(
    const ServedScene& scene, const ServedLayout* layout) {
  StatusOr<std::vector<std::string>> names = record::ListCalcObjects(*store_, scene.id);
  if (!names.ok()) {
    RELIGHT_LOG("scene %s: cannot list stored calculation objects, served without them: %s",
                scene.id.c_str(), names.status().ToString().c_str());
    return nullptr;
  }
  if (names->empty()) return nullptr;
  StatusOr<engine::EmbreeScene> occluders = InvalidArgumentError("not built");
  if (StatusOr<const engine::EmbreeDevice*> device = Embree(); device.ok()) {
    occluders = engine::EmbreeScene::BuildFromMesh(**device, scene.mesh);
  } else {
    occluders = device.status();
  }
  if (!occluders.ok()) {
    RELIGHT_LOG("scene %s: no Embree scene for the calculation objects: %s", scene.id.c_str(),
                occluders.status().ToString().c_str());
    return nullptr;
  }
  auto calcs = std::make_shared<ServedCalculations>();
  calcs->layout_version = layout != nullptr ? layout->version : 0;
  CalcEditReport report;
  for (const std::string& name : *names) {
    StatusOr<record::CalcObjectRecord> stored =
        record::GetCalcObject(*store_, scene.id, name, scene.num_patches());
    StatusOr<std::shared_ptr<const CalcGeometry>> geometry =
        stored.ok() ? CalcGeometryFromStored(scene, std::move(*stored))
                    : StatusOr<std::shared_ptr<const CalcGeometry>>(stored.status());
    StatusOr<std::shared_ptr<const ServedCalcObject>> object =
        geometry.ok() ? ForLayout(*occluders, *geometry, layout, nullptr, &report)
                      : StatusOr<std::shared_ptr<const ServedCalcObject>>(geometry.status());
    if (!object.ok()) {
      RELIGHT_LOG("scene %s: stored calculation object \"%s\" unusable, served without it: %s",
                  scene.id.c_str(), name.c_str(), object.status().ToString().c_str());
      continue;
    }
    calcs->objects.push_back(std::move(*object));
  }
  std::sort(calcs->objects.begin(), calcs->objects.end(),
            [](const auto& a, const auto& b) { return a->name() < b->name(); });
  RELIGHT_LOG("scene %s: %zu calculation object(s) loaded (%u point responses, direct %.1f ms)",
              scene.id.c_str(), calcs->objects.size(), report.responses, 1e3 * report.direct_s);
  return calcs;
}

SceneManager::Lighting SceneManager::CurrentLighting(const std::string& id) const {
  MutexLock lock(&mu_);
  auto it = entries_.find(id);
  if (it == entries_.end()) return {};
  return {it->second.layout, it->second.calcs};
}

StatusOr<std::shared_ptr<Mutex>> SceneManager::EditLock(const std::string& id) {
  MutexLock lock(&mu_);
  if (entries_.count(id) == 0) return NotFoundError("unknown scene " + id);
  std::shared_ptr<Mutex>& m = layout_locks_[id];
  if (!m) m = std::make_shared<Mutex>();
  return m;
}

StatusOr<v1::LayoutStatus> SceneManager::UpdateLayout(const v1::UpdateLayoutRequest& request) {
  const Clock::time_point t0 = Clock::now();
  const std::string& id = request.scene_id();
  RELIGHT_ASSIGN_OR_RETURN(const std::shared_ptr<Mutex> edit_mu, EditLock(id));
  MutexLock edit(edit_mu.get());
  RELIGHT_ASSIGN_OR_RETURN(std::shared_ptr<const ServedScene> scene, Acquire(id));
  const Lighting lighting = CurrentLighting(id);
  const std::shared_ptr<const ServedLayout>& current = lighting.layout;
  LayoutEditReport report;
  std::vector<std::size_t> todo;
  RELIGHT_ASSIGN_OR_RETURN(
      std::shared_ptr<ServedLayout> next,
      EditLayout(current.get(), request, options_.layout_limits, &todo, &report));
  const bool has_calcs = lighting.calcs != nullptr && !lighting.calcs->objects.empty();
  std::optional<engine::EmbreeScene> occluders;
  if (!todo.empty() || has_calcs) {
    RELIGHT_ASSIGN_OR_RETURN(const engine::EmbreeDevice* device, Embree());
    RELIGHT_ASSIGN_OR_RETURN(occluders, engine::EmbreeScene::BuildFromMesh(*device, scene->mesh));
  }
  if (!todo.empty()) {
    std::vector<ServedLuminaire*> pending;
    for (std::size_t k : todo) pending.push_back(&next->luminaires[k]);
    RELIGHT_RETURN_IF_ERROR(ComputeResponses(*scene, *occluders, pending, &report));
  }
  // The calculation objects' point responses for the new version (those of
  // unchanged luminaires are kept).
  std::shared_ptr<ServedCalculations> next_calcs;
  CalcEditReport calc_report;
  if (has_calcs) {
    next_calcs = std::make_shared<ServedCalculations>();
    next_calcs->layout_version = next->version;
    for (const auto& o : lighting.calcs->objects) {
      RELIGHT_ASSIGN_OR_RETURN(
          std::shared_ptr<const ServedCalcObject> object,
          ForLayout(*occluders, o->geometry, next.get(), o.get(), &calc_report));
      next_calcs->objects.push_back(std::move(object));
    }
  }
  std::vector<record::LuminaireRecordRef> refs;
  for (const ServedLuminaire& l : next->luminaires) {
    refs.push_back({&l.spec, l.response->direct, l.response->radiosity});
  }
  if (Status s = record::PutLayout(*store_, id, next->version, scene->num_patches(), refs);
      !s.ok()) {
    return s.WithContext("scene " + id + ": cannot store layout version " +
                         std::to_string(next->version) + "; still serving version " +
                         std::to_string(current ? current->version : 0));
  }
  std::shared_ptr<const ServedLayout> served = next;
  const bool live = Update(
      id,
      [&](Entry& e) {
        mu_.AssertHeld();  // Update runs this under mu_
        e.layout = served;
        e.calcs = next_calcs;
        e.layout_loaded = true;
        e.layout_version = served->version;
        e.num_luminaires = static_cast<uint32_t>(served->luminaires.size());
      },
      true);
  if (!live) return NotFoundError("scene " + id + " was deleted during the layout update");
  v1::LayoutStatus status = ToLayoutStatus(id, served.get(), false);
  status.set_recomputed(report.recomputed);
  status.set_reused(report.reused);
  status.set_direct_s(report.direct_s + calc_report.direct_s);
  status.set_solve_s(report.solve_s + calc_report.gather_s);
  status.set_direct_pairs(report.shadow_rays);
  status.set_total_s(Seconds(Clock::now() - t0));
  RELIGHT_LOG(
      "scene %s: layout v%llu, %zu luminaire(s): %u recomputed (direct %.1f ms, solves "
      "%.1f ms), %u reused, %.1f ms in all",
      id.c_str(), static_cast<unsigned long long>(served->version), served->luminaires.size(),
      report.recomputed, 1e3 * report.direct_s, 1e3 * report.solve_s, report.reused,
      1e3 * status.total_s());
  return status;
}

StatusOr<const engine::EmbreeDevice*> SceneManager::Embree() {
  MutexLock lock(&embree_mu_);
  if (!embree_) {
    RELIGHT_ASSIGN_OR_RETURN(engine::EmbreeDevice device, engine::EmbreeDevice::Create());
    embree_.emplace(std::move(device));
  }
  return &*embree_;
}

StatusOr<v1::LayoutStatus> SceneManager::GetLayout(const std::string& id, bool include_photometry) {
  RELIGHT_ASSIGN_OR_RETURN(std::shared_ptr<const ServedScene> scene, Acquire(id));
  return ToLayoutStatus(id, CurrentLighting(id).layout.get(), include_photometry);
}

StatusOr<v1::CalculationsStatus> SceneManager::UpdateCalculations(
    const v1::UpdateCalculationsRequest& request) {
  const Clock::time_point t0 = Clock::now();
  const std::string& id = request.scene_id();
  RELIGHT_ASSIGN_OR_RETURN(const std::shared_ptr<Mutex> edit_mu, EditLock(id));
  MutexLock edit(edit_mu.get());
  RELIGHT_ASSIGN_OR_RETURN(std::shared_ptr<const ServedScene> scene, Acquire(id));
  const Lighting lighting = CurrentLighting(id);
  const ServedCalculations* current = lighting.calcs.get();
  const CalcLimits& limits = options_.calc_limits;

  // Validate everything before computing or storing anything.
  std::map<std::string, std::shared_ptr<const ServedCalcObject>> next;
  if (current != nullptr) {
    for (const auto& o : current->objects) next[o->name()] = o;
  }
  std::set<std::string> removed;
  for (int k = 0; k < request.remove_size(); ++k) {
    const std::string& name = request.remove(k);
    if (next.count(name) == 0 || !removed.insert(name).second) {
      return NotFoundError("remove[" + std::to_string(k) + "]: calculation object \"" + name +
                           "\" is not in scene " + id);
    }
  }
  struct Todo {
    const v1::CalcObject* spec;
    engine::CalcGrid grid;
  };
  std::vector<Todo> todo;
  std::set<std::string> given;
  const uint64_t n = static_cast<uint64_t>(scene->num_patches());
  for (int k = 0; k < request.put_size(); ++k) {
    const v1::CalcObject& spec = request.put(k);
    const std::string where = "put[" + std::to_string(k) + "] \"" + spec.name() + "\"";
    if (!given.insert(spec.name()).second) {
      return InvalidArgumentError(where + ": name is given twice");
    }
    if (removed.count(spec.name()) != 0) {
      return InvalidArgumentError(where + ": name is both put and removed");
    }
    RELIGHT_ASSIGN_OR_RETURN(engine::CalcGrid grid, ResolveCalcObject(spec, where, *scene, limits));
    auto it = next.find(spec.name());
    if (it != next.end() &&
        it->second->geometry->spec().SerializeAsString() == spec.SerializeAsString()) {
      continue;  // unchanged: keep it
    }
    // The dense factors exist once before their unseen columns go.
    const uint64_t bytes = grid.points.size() * n * sizeof(float);
    if (bytes > options_.memory_budget_bytes) {
      return ResourceExhaustedError(
          where + ": " + std::to_string(grid.points.size()) + " points x " + std::to_string(n) +
          " patches need " + std::to_string(bytes) + " bytes of factors, over the " +
          "memory budget of " + std::to_string(options_.memory_budget_bytes));
    }
    todo.push_back({&spec, std::move(grid)});
  }
  for (const std::string& name : removed) next.erase(name);
  std::size_t count = next.size();
  for (const Todo& t : todo) count += next.count(t.spec->name()) == 0 ? 1 : 0;
  if (count > static_cast<std::size_t>(limits.max_objects)) {
    return InvalidArgumentError("scene " + id + " would have " + std::to_string(count) +
                                " calculation objects, more than the limit of " +
                                std::to_string(limits.max_objects));
  }

  CalcEditReport report;
  std::vector<std::shared_ptr<const ServedCalcObject>> made;
  if (!todo.empty()) {
    RELIGHT_ASSIGN_OR_RETURN(const engine::EmbreeDevice* device, Embree());
    RELIGHT_ASSIGN_OR_RETURN(engine::EmbreeScene occluders,
                             engine::EmbreeScene::BuildFromMesh(*device, scene->mesh));
    for (Todo& t : todo) {
      RELIGHT_ASSIGN_OR_RETURN(std::shared_ptr<const CalcGeometry> geometry,
                               ComputeCalcGeometry(*scene, occluders, *t.spec, std::move(t.grid),
                                                   options_.point_factors));
      RELIGHT_ASSIGN_OR_RETURN(
          std::shared_ptr<const ServedCalcObject> object,
          ForLayout(occluders, std::move(geometry), lighting.layout.get(), nullptr, &report));
      made.push_back(std::move(object));
      ++report.recomputed;
    }
  }
  // Durable before served: each new object, then the removals.
  for (const auto& o : made) {
    if (Status s = record::PutCalcObject(*store_, id, scene->num_patches(), o->geometry->record);
        !s.ok()) {
      return s.WithContext("scene " + id + ": cannot store calculation object \"" + o->name() +
                           "\"");
    }
  }
  for (const std::string& name : removed) {
    if (Status s = record::DeleteCalcObject(*store_, id, name); !s.ok()) {
      return s.WithContext("scene " + id + ": cannot remove calculation object \"" + name + "\"");
    }
  }
  for (auto& o : made) next[o->name()] = std::move(o);
  std::shared_ptr<ServedCalculations> served;
  if (!next.empty()) {
    served = std::make_shared<ServedCalculations>();
    served->layout_version = lighting.layout != nullptr ? lighting.layout->version : 0;
    for (auto& [name, o] : next) served->objects.push_back(std::move(o));
  }
  const bool live = Update(
      id,
      [&](Entry& e) {
        mu_.AssertHeld();  // Update runs this under mu_
        e.calcs = served;
      },
      false);
  if (!live) return NotFoundError("scene " + id + " was deleted during the calculations update");
  {
    MutexLock lock(&mu_);
    EvictLocked(id);
  }
  v1::CalculationsStatus status = ToCalculationsStatus(id, served.get(), false);
  status.set_recomputed(report.recomputed);
  status.set_total_s(Seconds(Clock::now() - t0));
  RELIGHT_LOG(
      "scene %s: %zu calculation object(s): %u computed (%u point responses, direct "
      "%.1f ms), %zu removed, %.1f ms in all",
      id.c_str(), served ? served->objects.size() : 0, report.recomputed, report.responses,
      1e3 * report.direct_s, removed.size(), 1e3 * status.total_s());
  return status;
}

StatusOr<v1::CalculationsStatus> SceneManager::GetCalculations(const std::string& id,
                                                               bool include_points) {
  RELIGHT_ASSIGN_OR_RETURN(std::shared_ptr<const ServedScene> scene, Acquire(id));
  return ToCalculationsStatus(id, CurrentLighting(id).calcs.get(), include_points);
}

StatusOr<uint64_t> SceneManager::Subscribe(const std::string& id, Watcher fn) {
  v1::SceneStatus now;
  uint64_t token = 0;
  {
    MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it == entries_.end()) return NotFoundError("unknown scene " + id);
    token = next_token_++;
    it->second.watchers[token] = fn;
    token_scene_[token] = id;
    now = ToStatus(it->second);
  }
  fn(now);
  return token;
}

void SceneManager::Unsubscribe(uint64_t token) {
  MutexLock lock(&mu_);
  auto it = token_scene_.find(token);
  if (it == token_scene_.end()) return;
  auto e = entries_.find(it->second);
  if (e != entries_.end()) e->second.watchers.erase(token);
  token_scene_.erase(it);
}

bool SceneManager::Update(const std::string& id, const std::function<void(Entry&)>& change,
                          bool force_notify) {
  std::vector<Watcher> notify;
  v1::SceneStatus status;
  {
    MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it == entries_.end()) return false;  // deleted meanwhile
    Entry& e = it->second;
    change(e);
    const Clock::time_point now = Clock::now();
    if (!force_notify && now - e.last_notified < kNotifyEvery) return true;
    e.last_notified = now;
    if (e.watchers.empty()) return true;
    status = ToStatus(e);
    for (const auto& [token, fn] : e.watchers) notify.push_back(fn);
  }
  for (const Watcher& fn : notify) fn(status);
  return true;
}

double SceneManager::RemainingS(const Entry& e, Clock::time_point now) {
  engine::StageProgress p;
  p.fraction = e.stage_fraction;
  p.elapsed_s = Seconds(now - e.job_stage_started);
  p.first_fraction = e.first_fraction;
  if (e.stage_fraction > 0) p.since_first_s = Seconds(now - e.first_report);
  return engine::RemainingSeconds(e.prediction, e.job_stage, p);
}

double SceneManager::JobProgress(const Entry& e, Clock::time_point now) {
  const double elapsed = Seconds(now - e.job_started);
  const double left = RemainingS(e, now);
  return elapsed + left > 0 ? elapsed / (elapsed + left) : 0;
}

v1::SceneStatus SceneManager::ToStatus(const Entry& e) {
  v1::SceneStatus s;
  s.set_scene_id(e.id);
  s.set_name(e.name);
  s.set_state(e.state);
  s.set_failure(e.failure);
  s.set_progress(e.progress);
  double eta = -1;  // queued: it depends on the jobs ahead
  if (e.state == v1::READY) {
    eta = 0;
  } else if (e.state == v1::FORM_FACTORS || e.state == v1::FACTORING) {
    eta = RemainingS(e, Clock::now());
  }
  s.set_eta_s(eta);
  s.set_num_patches(e.num_patches);
  s.set_num_surfaces(e.num_surfaces);
  std::vector<std::string> names = e.groups;
  if (e.layout) names.insert(names.end(), e.layout->circuits.begin(), e.layout->circuits.end());
  std::sort(names.begin(), names.end());
  names.erase(std::unique(names.begin(), names.end()), names.end());
  for (const std::string& g : names) s.add_emitter_groups(g);
  s.set_layout_version(e.layout_version);
  s.set_num_luminaires(e.num_luminaires);
  *s.mutable_timings() = e.timings;
  s.set_resident(e.served != nullptr);
  s.set_factor_bytes(e.factor_bytes);
  s.set_created_unix_ms(e.created_unix_ms);
  if (e.energy_balance) {
    v1::Rgb* b = s.mutable_energy_balance();
    b->set_r(static_cast<float>((*e.energy_balance)[0]));
    b->set_g(static_cast<float>((*e.energy_balance)[1]));
    b->set_b(static_cast<float>((*e.energy_balance)[2]));
  }
  return s;
}

SceneManager::Stats SceneManager::stats() const {
  MutexLock lock(&mu_);
  Stats s = stats_;
  for (const auto& [id, e] : entries_) {
    if (e.served) {
      ++s.resident_scenes;
      s.resident_bytes += e.served->resident_bytes();
    }
    if (e.layout) s.resident_bytes += e.layout->resident_bytes();
    if (e.calcs) s.resident_bytes += e.calcs->resident_bytes();
  }
  return s;
}

}  // namespace relight::service
