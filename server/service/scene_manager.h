// SceneManager: the registry of scenes and the pipeline that makes them
// servable, independent of gRPC.
//
// Lifecycle of a scene (ids are content hashes, so the same scene with the
// same options is the same entry):
//   Submit: meshes the validated scene (cheap next to a factorization), writes scene + mesh to
//     the store durably, and queues its factorization; or finds it in memory
//     or in the store (cache hit, READY at once).
//   Job (on the manager's own Boost.Asio pool, factor_workers threads):
//     FORM_FACTORS -> FACTORING (assembly, Cholesky per channel, emitter-group
//     responses) -> store the factor -> READY; or FAILED with the reason.
//   Acquire: a READY scene for serving; loads the factor from the store if it
//     is not resident, keeping resident factors under the memory budget
//     (least recently used out; requests in flight keep theirs alive). A
//     stored factor that is missing or corrupt is recomputed from the stored
//     scene automatically.
//   Delete: cancels running work and removes the scene and its cached data.
//   UpdateLayout: a new version of a READY scene's luminaire layout (its own
//     resource, not part of the id): the new and changed luminaires get a
//     direct pass and one back-substitution each, the new version is stored
//     durably and then served; the factor is never recomputed. A layout is
//     loaded with its scene's factor and stays in memory when the factor is
//     evicted.
//   UpdateCalculations: adds, replaces and removes a READY scene's
//     calculation objects (points and grids; their own resources, not part
//     of the id): a new or changed object gets its point-to-patch factors
//     and every luminaire's point response, is stored durably and then
//     served. A layout edit recomputes the point responses of the
//     luminaires it changed. Layout and calculations are published together
//     (CurrentLighting), and their edits share the scene's edit lock.
// On Create, every stored scene is registered: READY (loaded on first use) if
// its factor is stored, else re-queued from its stored source.
//
// The manager schedules (jobs, states, watchers, memory eviction); records
// are written and read through the record codec (server/record/), and a
// served scene is made from a record's parts by BuildServedScene only.
//
// Thread safety: every method may be called from any thread. Submit, Acquire
// of a non-resident scene, and Delete do store I/O: call them from the
// service's own executors, not from gRPC reactions. Watchers are called
// without the manager's lock held, from the thread that made the change.
#pragma once

// clang-format off
#include <utility>  // before Boost.Asio: Boost 1.74 + g++ 12 in C++20 need it

#include <boost/asio/thread_pool.hpp>
// clang-format on

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/mutex.h"
#include "server/common/status.h"
#include "server/engine/embree_scene.h"
#include "server/engine/factor_hooks.h"
#include "server/engine/job_cost.h"
#include "server/record/record_codec.h"
#include "server/service/served_calculations.h"
#include "server/service/served_layout.h"
#include "server/service/served_scene.h"
#include "server/service/upload_assembler.h"
#include "storage/scene_store.h"

namespace relight::service {

struct SceneManagerOptions {
  // limits.scene.max_patches 0 (the default here): derived per scene from
  // job_memory_bytes, the most patches whose factorization fits in it with
  // the scene's distinct channels (engine::MaxPatchesWithin). A positive
  // value is a cap of its own as well.
  UploadLimits limits = [] {
    UploadLimits l;
    l.scene.max_patches = 0;
    return l;
  }();
  int factor_workers = 1;    // concurrent factorizations (each uses all BLAS threads)
  int max_queued_jobs = 16;  // QUEUED + running; more is RESOURCE_EXHAUSTED
  // Resident factors and responses; 0: half of the machine's memory
  // (engine::PhysicalMemoryBytes).
  uint64_t memory_budget_bytes = 0;
  // What one factorization job may hold at its peak (G and every channel's
  // factor, engine::PeakBytes); 0: 85% of the machine's memory. Resident
  // scenes are evicted to make room when a job starts.
  uint64_t job_memory_bytes = 0;
  LayoutLimits layout_limits;
  CalcLimits calc_limits;
  engine::PointFactorOptions point_factors;  // num_threads 0: all
};

class SceneManager {
 public:
  struct Stats {
    uint64_t uploads = 0, cache_hits = 0, cache_misses = 0;
    uint64_t factorizations = 0, factorizations_failed = 0;
    uint32_t queued_jobs = 0, running_jobs = 0;
    uint32_t resident_scenes = 0;
    uint64_t resident_bytes = 0;
  };

  // `store` is not owned and must outlive the manager. Registers every
  // stored scene (see above). Errors: those of store->List().
  static StatusOr<std::unique_ptr<SceneManager>> Create(const SceneManagerOptions& options,
                                                        storage::SceneStore* store);
  ~SceneManager();  // Shutdown()
  SceneManager(const SceneManager&) = delete;
  SceneManager& operator=(const SceneManager&) = delete;

  struct SubmitResult {
    std::string id;
    v1::SceneState state = v1::SCENE_STATE_UNSPECIFIED;
    bool cache_hit = false;
    uint32_t num_patches = 0;
  };
  // Registers an uploaded, validated scene. Returns at once (never waits for
  // form factors or factorization). Errors: INVALID_ARGUMENT from meshing
  // (too many patches, bad options); RESOURCE_EXHAUSTED when the job queue
  // is full or the store is full; the store's errors.
  StatusOr<SubmitResult> Submit(UploadedScene scene) EXCLUDES(mu_);

  // NOT_FOUND for an unknown id.
  StatusOr<v1::SceneStatus> Get(const std::string& id) const EXCLUDES(mu_);
  std::vector<v1::SceneStatus> List() const EXCLUDES(mu_);
  // Cancels and removes; returns whether the scene existed.
  StatusOr<bool> Delete(const std::string& id) EXCLUDES(mu_);

  // The scene if it is READY and resident (no I/O); nullptr otherwise.
  std::shared_ptr<const ServedScene> TryAcquireResident(const std::string& id) EXCLUDES(mu_);
  // The READY scene, loading it from the store if needed. NOT_FOUND (unknown
  // id), FAILED_PRECONDITION naming the state when it is not READY (or the
  // stored factor was bad and is being recomputed).
  StatusOr<std::shared_ptr<const ServedScene>> Acquire(const std::string& id) EXCLUDES(mu_);

  // What relights of a scene answer with: its luminaire layout and its
  // calculation objects (made for that layout), as served now; nullptr where
  // it has none or they are not loaded (they are loaded with the factor, by
  // Acquire). No I/O.
  struct Lighting {
    std::shared_ptr<const ServedLayout> layout;
    std::shared_ptr<const ServedCalculations> calcs;
  };
  Lighting CurrentLighting(const std::string& id) const EXCLUDES(mu_);
  // Edits the layout of a READY scene (served_layout.h, EditLayout) and
  // returns once the new version is durable and served; edits of one scene
  // are serialized (of different scenes, they run side by side). Errors: those of Acquire and
  // EditLayout, the direct pass's and the solve's, the store's (then nothing changed).
  StatusOr<v1::LayoutStatus> UpdateLayout(const v1::UpdateLayoutRequest& request)
      EXCLUDES(mu_, embree_mu_);
  // The layout of a READY scene (loading the scene if needed).
  StatusOr<v1::LayoutStatus> GetLayout(const std::string& id, bool include_photometry)
      EXCLUDES(mu_);
  // Edits the calculation objects of a READY scene and returns once they
  // are durable and served. Every object is validated before anything is
  // computed or stored; an object given again unchanged is not recomputed.
  // Errors: those of Acquire and ResolveCalcObject; INVALID_ARGUMENT for a
  // name given twice, removed and put at once, or more than
  // calc_limits.max_objects objects; NOT_FOUND for a removed name that is
  // not there; RESOURCE_EXHAUSTED when an object's factors would not fit the
  // memory budget; the gather's and the store's (then nothing is served
  // differently; objects stored before a failing write stay stored and are
  // served after a restart).
  StatusOr<v1::CalculationsStatus> UpdateCalculations(const v1::UpdateCalculationsRequest& request)
      EXCLUDES(mu_, embree_mu_);
  // The calculation objects of a READY scene (loading the scene if needed).
  StatusOr<v1::CalculationsStatus> GetCalculations(const std::string& id, bool include_points)
      EXCLUDES(mu_);

  // Calls `fn` with the current status and after every change (progress at
  // most every 100 ms). Returns a token for Unsubscribe; NOT_FOUND if unknown.
  using Watcher = std::function<void(const v1::SceneStatus&)>;
  StatusOr<uint64_t> Subscribe(const std::string& id, Watcher fn) EXCLUDES(mu_);
  void Unsubscribe(uint64_t token) EXCLUDES(mu_);

  Stats stats() const EXCLUDES(mu_);

  // Cancels running jobs, waits for the pool. Idempotent.
  void Shutdown() EXCLUDES(mu_);

 private:
  using Clock = std::chrono::steady_clock;
  struct Entry {
    std::string id, name;
    v1::SceneState state = v1::QUEUED;
    std::string failure;
    double progress = 0;
    // Of the running job, for the ETA: the stages' predicted seconds, the
    // stage it is in (kFinishing is still FACTORING to clients), since when,
    // and how far (fraction of its pairs or flops).
    engine::StagePrediction prediction;
    engine::JobStage job_stage = engine::JobStage::kFormFactors;
    Clock::time_point job_stage_started, first_report;
    double stage_fraction = 0, first_fraction = 0;  // now, at the first report
    Clock::time_point enqueued, stage_started, job_started;
    v1::StageTimings timings;
    uint32_t num_patches = 0, num_surfaces = 0;
    std::vector<std::string> groups;
    int64_t created_unix_ms = 0;
    uint64_t factor_bytes = 0;
    std::shared_ptr<engine::CancellationToken> cancel;
    std::shared_ptr<const ServedScene> served;            // resident factor, if any
    std::optional<std::array<double, 3>> energy_balance;  // from `served`, once it was loaded
    std::shared_ptr<const ServedLayout> layout;           // the luminaire layout, if any and loaded
    std::shared_ptr<const ServedCalculations> calcs;      // made for `layout`, if any and loaded
    bool layout_loaded = false;   // `layout` and `calcs` say what the store has
    uint64_t layout_version = 0;  // as stored (known before loading)
    uint32_t num_luminaires = 0;
    bool factor_stored = false;  // loadable from the store
    uint64_t last_used = 0;      // LRU tick
    Clock::time_point last_notified;
    std::map<uint64_t, Watcher> watchers;
  };
  struct Job {
    std::string id;
    UploadedScene scene;
    engine::Mesh mesh;
    std::shared_ptr<engine::CancellationToken> cancel;
    // Filled in by RunPipeline, for LearnRates once the factor is stored.
    engine::JobShape shape{};
    double form_factors_s = 0, factoring_s = 0;
    Clock::time_point factored{};
  };

  SceneManager(const SceneManagerOptions& options, storage::SceneStore* store);
  // `scene`'s mesh limits: options_.limits.scene with max_patches derived
  // from the job memory budget (see SceneManagerOptions) when it is 0 or
  // the budget allows fewer.
  engine::SceneLimits MeshLimits(const UploadedScene& scene) const;
  // The rates the job's time model uses now, with the GEMM rate of its
  // scalar measured once when the job is large enough for it to matter.
  engine::MachineRates RatesFor(const engine::JobShape& shape) EXCLUDES(mu_);
  // Learns from a finished job: its form-factor pair rate, how its
  // factorization compared with the model, and its finishing rate.
  void LearnRates(const Job& job, double finishing_s) EXCLUDES(mu_);
  Status Restore() EXCLUDES(mu_);
  // Queues the job; RESOURCE_EXHAUSTED when full.
  Status EnqueueLocked(Entry& e, Job job) REQUIRES(mu_);
  void RunJob(Job job) EXCLUDES(mu_);
  Status RunPipeline(Job& job, std::shared_ptr<const ServedScene>* served);
  StatusOr<std::shared_ptr<const ServedScene>> LoadFromStore(const std::string& id) EXCLUDES(mu_);
  // Reads the stored layout and calculation objects of `scene` into its
  // entry unless they are loaded already. A stored layout or object that is
  // unusable is logged and dropped; the scene is served without it.
  void LoadLayoutIfNeeded(const ServedScene& scene) EXCLUDES(mu_, embree_mu_);
  // The stored calculation objects of `scene`, for `layout`.
  std::shared_ptr<const ServedCalculations> LoadCalculations(const ServedScene& scene,
                                                             const ServedLayout* layout)
      EXCLUDES(embree_mu_);
  // The lock that serializes layout and calculation edits of scene `id`;
  // NOT_FOUND for an unknown scene.
  StatusOr<std::shared_ptr<Mutex>> EditLock(const std::string& id) EXCLUDES(mu_);
  // Re-queues a READY-on-disk scene whose stored factor is unusable.
  Status RequeueFromStore(const std::string& id) EXCLUDES(mu_);
  // Makes `e` (an entry of entries_, so the caller holds mu_) the READY, not
  // resident entry of the stored record `info` (which has a factor): loaded
  // on first use.
  static void FillReadyFromStoreLocked(Entry& e, const storage::SceneInfo& info);
  // Runs `change` on the entry under the lock and notifies watchers outside
  // it. Returns false (and runs nothing) if the scene was deleted. `change`
  // runs with mu_ held (it may call mu_.AssertHeld() to say so).
  bool Update(const std::string& id, const std::function<void(Entry&)>& change, bool force_notify)
      EXCLUDES(mu_);
  static v1::SceneStatus ToStatus(const Entry& e);
  // Of a job in FORM_FACTORS or FACTORING at `now`: the seconds it has left
  // (engine::RemainingSeconds), and the share of its time that is done,
  // elapsed / (elapsed + left), which is what the progress bar shows.
  static double RemainingS(const Entry& e, Clock::time_point now);
  static double JobProgress(const Entry& e, Clock::time_point now);
  // Drops least-recently-used resident scenes (not `keep`) until the
  // resident bytes are at most `budget` (default: the memory budget).
  void EvictLocked(const std::string& keep) REQUIRES(mu_);
  void EvictLocked(const std::string& keep, uint64_t budget) REQUIRES(mu_);

  const SceneManagerOptions options_;
  storage::SceneStore* const store_;
  boost::asio::thread_pool pool_;

  // The Embree device of the layout edits' direct passes, made on first use
  // (a device is safe to build scenes on from many threads).
  StatusOr<const engine::EmbreeDevice*> Embree() EXCLUDES(embree_mu_);
  Mutex embree_mu_;
  std::optional<engine::EmbreeDevice> embree_ GUARDED_BY(embree_mu_);

  mutable Mutex mu_;
  // Per scene, the lock that serializes its layout edits (held across the
  // direct passes, the solves and the store write; taken before mu_, never
  // under it). Entries live as long as the manager: one small mutex per
  // scene ever edited.
  std::map<std::string, std::shared_ptr<Mutex>> layout_locks_ GUARDED_BY(mu_);
  std::map<std::string, Entry> entries_ GUARDED_BY(mu_);
  Stats stats_ GUARDED_BY(mu_);  // the resident fields are derived in stats()
  uint64_t next_token_ GUARDED_BY(mu_) = 1;
  std::map<uint64_t, std::string> token_scene_ GUARDED_BY(mu_);
  uint64_t lru_tick_ GUARDED_BY(mu_) = 0;
  // Per scalar (float, double): the time model's rates, learned from jobs.
  engine::MachineRates rates_[2] GUARDED_BY(mu_);
  bool gemm_measured_[2] GUARDED_BY(mu_) = {false, false};
  bool shut_down_ GUARDED_BY(mu_) = false;
};

}  // namespace relight::service
