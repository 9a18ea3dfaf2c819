// End-to-end tests of the relight.v1 service: a real RelightServer on a real
// SQLite file, reached through an in-process channel and through loopback TCP
// (port 0); the same cases run over both. Results are compared with the
// engine's own direct solve of the same scene.
#include <grpcpp/generic/generic_stub.h>
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <random>
#include <regex>
#include <sstream>
#include <thread>

#include "health.grpc.pb.h"
#include "server/engine/job_cost.h"
#include "tests/service/service_fixture.h"

namespace relight::testing {
namespace {

std::string TransportName(const ::testing::TestParamInfo<Transport>& p) {
  return p.param == Transport::kInProcess ? "InProcess" : "Tcp";
}

class ServiceTest : public ::testing::TestWithParam<Transport> {
 protected:
  ServiceTest() : fx_(GetParam()) {}

  std::string UploadReady(double max_edge_m = 0.25) {
    auto up = fx_.client().Upload(BoxScene(), BoxUploadOptions(max_edge_m));
    EXPECT_TRUE(up.ok()) << up.status().ToString();
    auto ready = fx_.client().WaitReady(up->scene_id());
    EXPECT_TRUE(ready.ok()) << ready.status().ToString();
    EXPECT_EQ(ready->state(), v1::READY);
    return up->scene_id();
  }

  ServerFixture fx_;
};

v1::RelightRequest DenseRequest(const std::string& id, uint64_t rid, int n, uint64_t seed) {
  v1::RelightRequest r;
  r.set_scene_id(id);
  r.set_request_id(rid);
  std::mt19937 rng(static_cast<uint32_t>(seed));
  std::uniform_real_distribution<float> u(0, 1);
  for (int i = 0; i < 3 * n; ++i) r.mutable_dense()->add_rgb(u(rng) < 0.2f ? 4 * u(rng) : 0.0f);
  return r;
}

v1::RelightRequest SparseRequest(const std::string& id, uint64_t rid, int n, uint64_t seed) {
  v1::RelightRequest r;
  r.set_scene_id(id);
  r.set_request_id(rid);
  std::mt19937 rng(static_cast<uint32_t>(seed));
  for (int k = 0; k < 5; ++k) {
    r.mutable_sparse()->add_patches(static_cast<uint32_t>(rng() % static_cast<uint32_t>(n)));
    for (int c = 0; c < 3; ++c) r.mutable_sparse()->add_rgb(float(rng() % 100) / 10.0f);
  }
  return r;
}

v1::RelightRequest GroupRequest(const std::string& id, uint64_t rid, float ceiling, float front) {
  v1::RelightRequest r;
  r.set_scene_id(id);
  r.set_request_id(rid);
  v1::Rgb c;
  c.set_r(ceiling);
  c.set_g(ceiling * 0.5f);
  c.set_b(ceiling * 0.25f);
  (*r.mutable_groups()->mutable_scales())["ceiling"] = c;
  v1::Rgb f;
  f.set_r(front);
  f.set_g(front);
  f.set_b(front);
  (*r.mutable_groups()->mutable_scales())["front"] = f;
  return r;
}

TEST_P(ServiceTest, UploadWatchAndStreamOfRelightsMatchTheEngine) {
  const std::string id = UploadReady();
  const DirectSolver direct(BoxScene(), BoxUploadOptions());
  const int n = direct.num_patches();
  auto stream = fx_.client().OpenRelightStream();
  std::vector<v1::RelightRequest> sent;
  for (int k = 0; k < 100; ++k) {
    v1::RelightRequest r = k % 3 == 0   ? DenseRequest(id, 1000 + k, n, k)
                           : k % 3 == 1 ? SparseRequest(id, 1000 + k, n, k)
                                        : GroupRequest(id, 1000 + k, 0.1f * k, 1.0f);
    if (k % 2 == 0) r.set_encoding(v1::FLOAT_LE_BYTES);
    sent.push_back(r);
  }
  // Pipelined: the writer runs ahead of the reader (the server holds at most
  // kMaxInFlight per stream, so a client must read while it writes).
  std::thread writer([&] {
    for (const v1::RelightRequest& r : sent) ASSERT_TRUE(stream->Write(r));
  });
  for (int k = 0; k < 100; ++k) {
    v1::RelightResponse resp;
    ASSERT_TRUE(stream->Read(&resp)) << "response " << k;
    ASSERT_EQ(resp.request_id(), sent[static_cast<std::size_t>(k)].request_id());  // in order
    ASSERT_EQ(resp.error().code(), 0) << resp.error().message();
    EXPECT_EQ(resp.path(), k % 3 == 2 ? v1::GROUP_RESPONSES : v1::TRIANGULAR_SOLVE);
    const std::vector<float> want =
        direct.Solve(direct.EmissionOf(sent[static_cast<std::size_t>(k)]));
    EXPECT_LT(RelativeError(client::Radiosity(resp), want), 1e-5) << "request " << k;
  }
  writer.join();
  EXPECT_TRUE(stream->Close().ok());
}

// The scene's own emission, built here from the surfaces the test uploaded.
std::vector<float> OwnEmission(const client::SceneData& scene, const DirectSolver& direct) {
  std::vector<float> e;
  for (const engine::Patch& p : direct.served().mesh.patches) {
    const v1::Rgb& c = scene.surfaces[static_cast<std::size_t>(p.surface)].emission();
    e.insert(e.end(), {c.r(), c.g(), c.b()});
  }
  return e;
}

TEST_P(ServiceTest, OwnEmissionIsTheUploadedEmission) {
  // Every emitter grouped: answered from the group responses.
  const std::string id = UploadReady();
  const DirectSolver direct(BoxScene(), BoxUploadOptions());
  v1::RelightRequest r;
  r.set_scene_id(id);
  r.mutable_own();
  auto grouped = fx_.client().Solve(r);
  ASSERT_TRUE(grouped.ok()) << grouped.status().ToString();
  EXPECT_EQ(grouped->path(), v1::GROUP_RESPONSES);
  EXPECT_LT(
      RelativeError(client::Radiosity(*grouped), direct.Solve(OwnEmission(BoxScene(), direct))),
      1e-5);

  // An ungrouped emitter: the full solve, still the uploaded emission.
  client::SceneData loose = BoxScene();
  loose.surfaces[3].set_emitter_group("");
  auto up = fx_.client().Upload(loose, BoxUploadOptions());
  ASSERT_TRUE(up.ok()) << up.status().ToString();
  ASSERT_TRUE(fx_.client().WaitReady(up->scene_id()).ok());
  r.set_scene_id(up->scene_id());
  auto full = fx_.client().Solve(r);
  ASSERT_TRUE(full.ok()) << full.status().ToString();
  EXPECT_EQ(full->path(), v1::TRIANGULAR_SOLVE);
  const DirectSolver loose_direct(loose, BoxUploadOptions());
  EXPECT_LT(
      RelativeError(client::Radiosity(*full), loose_direct.Solve(OwnEmission(loose, loose_direct))),
      1e-5);
}

TEST_P(ServiceTest, ReuploadIsACacheHit) {
  const std::string id = UploadReady();
  const auto before = fx_.client().GetServerStats();
  ASSERT_TRUE(before.ok());
  auto again = fx_.client().Upload(BoxScene(), BoxUploadOptions());
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->scene_id(), id);
  EXPECT_EQ(again->state(), v1::READY);
  EXPECT_TRUE(again->cache_hit());
  const auto after = fx_.client().GetServerStats();
  EXPECT_EQ(after->factorizations(), before->factorizations());
  EXPECT_EQ(after->cache_hits(), before->cache_hits() + 1);
  // Different options are a different scene.
  auto other = fx_.client().Upload(BoxScene(), BoxUploadOptions(0.5));
  ASSERT_TRUE(other.ok());
  EXPECT_NE(other->scene_id(), id);
}

TEST_P(ServiceTest, RestartServesTheSceneWithoutUpload) {
  const std::string id = UploadReady();
  const DirectSolver direct(BoxScene(), BoxUploadOptions());
  v1::RelightRequest r = DenseRequest(id, 7, direct.num_patches(), 3);
  auto first = fx_.client().Solve(r);
  ASSERT_TRUE(first.ok());
  fx_.Restart();
  auto st = fx_.client().GetScene(id);
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  EXPECT_EQ(st->state(), v1::READY);
  auto second = fx_.client().Solve(r);
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  EXPECT_EQ(client::Radiosity(*first), client::Radiosity(*second));  // bit-identical
  auto g = fx_.client().Solve(GroupRequest(id, 8, 1, 1));            // responses were stored too
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  EXPECT_EQ(g->path(), v1::GROUP_RESPONSES);
  const auto stats = fx_.client().GetServerStats();
  EXPECT_EQ(stats->factorizations(), 0u);
}

// Regression: once the load path went through the record codec, it held a
// stored READY scene to the server's current size limits, so lowering
// --max-patches turned a servable scene into INVALID_ARGUMENT. A stored
// factor is served as it was made.
TEST_P(ServiceTest, StoredSceneIsServedAfterTheLimitsAreLowered) {
  const std::string id = UploadReady();
  const DirectSolver direct(BoxScene(), BoxUploadOptions());
  v1::RelightRequest r = DenseRequest(id, 9, direct.num_patches(), 2);
  auto first = fx_.client().Solve(r);
  ASSERT_TRUE(first.ok());
  fx_.options().scenes.limits.scene.max_patches = direct.num_patches() - 1;
  fx_.options().scenes.limits.scene.max_faces = 1;
  fx_.Restart();
  auto second = fx_.client().Solve(r);
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  EXPECT_EQ(client::Radiosity(*first), client::Radiosity(*second));
}

// The patch limit is what the job memory budget holds: a scene that fits
// is factored, a finer mesh of it is refused at upload with the count the
// budget allows for its channels and why, and nothing of it is stored.
TEST_P(ServiceTest, PatchLimitIsWhatTheJobMemoryBudgetHolds) {
  const int n = DirectSolver(BoxScene(), BoxUploadOptions()).num_patches();
  // Enough for n patches with three channels, whatever the box's are.
  const uint64_t budget = engine::PeakBytes({n, {n, n, n}, engine::Scalar::kFloat}).total();
  fx_.options().scenes.job_memory_bytes = budget;
  fx_.Restart();
  UploadReady();
  auto fine = fx_.client().Upload(BoxScene(), BoxUploadOptions(0.05));
  ASSERT_FALSE(fine.ok());
  EXPECT_EQ(fine.status().code(), StatusCode::kInvalidArgument);
  const std::string& m = fine.status().message();
  std::smatch match;
  ASSERT_TRUE(std::regex_search(
      m, match,
      std::regex("mesh: (?:more than )?([0-9]+) patches exceed the limit of ([0-9]+) "
                 "\\(the most this server's job memory budget of "
                 "[0-9.]+ GB holds for ([1-3]) distinct reflectance "
                 "channel\\(s\\) in float: .*--job-memory-mb")))
      << m;
  const int channels = std::stoi(match[3]);
  EXPECT_EQ(std::stoll(match[2]),
            engine::MaxPatchesWithin(budget, channels, engine::Scalar::kFloat));
  EXPECT_GT(std::stoll(match[1]), std::stoll(match[2]));
  EXPECT_GE(std::stoll(match[2]), n);
  auto scenes = fx_.client().ListScenes();
  ASSERT_TRUE(scenes.ok());
  EXPECT_EQ(scenes->size(), 1u);  // only the one that fits
}

TEST_P(ServiceTest, BadRequestsGetTheirOwnErrorAndTheStreamStaysOpen) {
  const std::string id = UploadReady();
  const DirectSolver direct(BoxScene(), BoxUploadOptions());
  const int n = direct.num_patches();
  auto stream = fx_.client().OpenRelightStream();
  std::vector<std::pair<v1::RelightRequest, int>> cases;
  v1::RelightRequest short_dense = DenseRequest(id, 1, n, 1);
  short_dense.mutable_dense()->mutable_rgb()->RemoveLast();
  cases.push_back({short_dense, grpc::StatusCode::INVALID_ARGUMENT});
  v1::RelightRequest unknown_group = GroupRequest(id, 2, 1, 1);
  (*unknown_group.mutable_groups()->mutable_scales())["nope"] = v1::Rgb();
  cases.push_back({unknown_group, grpc::StatusCode::NOT_FOUND});
  cases.push_back({DenseRequest("no-such-scene", 3, n, 1), grpc::StatusCode::NOT_FOUND});
  v1::RelightRequest bad_patch = SparseRequest(id, 4, n, 1);
  bad_patch.mutable_sparse()->set_patches(0, static_cast<uint32_t>(n));
  cases.push_back({bad_patch, grpc::StatusCode::INVALID_ARGUMENT});
  v1::RelightRequest negative = DenseRequest(id, 5, n, 1);
  negative.mutable_dense()->set_rgb(7, -1.0f);
  cases.push_back({negative, grpc::StatusCode::INVALID_ARGUMENT});
  v1::RelightRequest empty;
  empty.set_scene_id(id);
  empty.set_request_id(6);
  cases.push_back({empty, grpc::StatusCode::INVALID_ARGUMENT});
  cases.push_back({DenseRequest(id, 7, n, 2), 0});
  for (const auto& [req, code] : cases) ASSERT_TRUE(stream->Write(req));
  for (const auto& [req, code] : cases) {
    v1::RelightResponse resp;
    ASSERT_TRUE(stream->Read(&resp));
    EXPECT_EQ(resp.request_id(), req.request_id());
    EXPECT_EQ(resp.error().code(), code)
        << "request " << req.request_id() << ": " << resp.error().message();
    if (code != 0) {
      EXPECT_FALSE(resp.error().message().empty());
    }
  }
  EXPECT_TRUE(stream->Close().ok());
  // The unary form returns errors as the RPC status.
  auto unary = fx_.client().Solve(short_dense);
  EXPECT_EQ(unary.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(unary.status().message().find("dense emission has"), std::string::npos);
}

TEST_P(ServiceTest, DeleteCancelsARunningFactorization) {
  // Fine enough that form factors take a while on two cores.
  auto up = fx_.client().Upload(BoxScene(), BoxUploadOptions(0.04));
  ASSERT_TRUE(up.ok()) << up.status().ToString();
  EXPECT_EQ(up->state(), v1::QUEUED);
  EXPECT_GT(up->num_patches(), 3000u);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  auto gone = fx_.client().DeleteScene(up->scene_id());
  ASSERT_TRUE(gone.ok());
  EXPECT_TRUE(*gone);
  EXPECT_EQ(fx_.client().GetScene(up->scene_id()).status().code(), StatusCode::kNotFound);
  auto stats = fx_.client().GetServerStats();
  for (int i = 0; i < 100 && stats->running_jobs() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    stats = fx_.client().GetServerStats();
  }
  EXPECT_EQ(stats->running_jobs(), 0u);  // the job stopped: cancelled, not finished
  EXPECT_EQ(stats->factorizations(), 0u);
  EXPECT_EQ(fx_.client().Solve(DenseRequest(up->scene_id(), 1, 1, 1)).status().code(),
            StatusCode::kNotFound);
}

TEST_P(ServiceTest, NotReadySceneIsFailedPrecondition) {
  auto up = fx_.client().Upload(BoxScene(), BoxUploadOptions(0.05));
  ASSERT_TRUE(up.ok());
  auto r =
      fx_.client().Solve(DenseRequest(up->scene_id(), 1, static_cast<int>(up->num_patches()), 1));
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition) << r.status().ToString();
  EXPECT_TRUE(fx_.client().DeleteScene(up->scene_id()).ok());
}

TEST_P(ServiceTest, ConcurrentStreamsAreCorrectAndBatched) {
  const std::string id = UploadReady();
  const DirectSolver direct(BoxScene(), BoxUploadOptions());
  const int n = direct.num_patches();
  std::atomic<int> bad{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      auto stream = fx_.client().OpenRelightStream();
      std::vector<v1::RelightRequest> sent;
      for (int k = 0; k < 30; ++k) {
        sent.push_back(DenseRequest(id, static_cast<uint64_t>(t * 100 + k), n,
                                    static_cast<uint64_t>(t * 100 + k)));
        if (!stream->Write(sent.back())) ++bad;
      }
      for (const v1::RelightRequest& req : sent) {
        v1::RelightResponse resp;
        if (!stream->Read(&resp) || resp.request_id() != req.request_id() ||
            resp.error().code() != 0 ||
            RelativeError(client::Radiosity(resp),
                          direct.Solve(req.dense().rgb().empty()
                                           ? std::vector<float>()
                                           : std::vector<float>(req.dense().rgb().begin(),
                                                                req.dense().rgb().end()))) > 1e-5) {
          ++bad;
        }
      }
      if (!stream->Close().ok()) ++bad;
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(bad.load(), 0);
  const auto stats = fx_.client().GetServerStats();
  EXPECT_GT(stats->max_batch_size(), 1u);
  EXPECT_GT(stats->mean_batch_size(), 1.0);
  EXPECT_EQ(stats->relight_requests(), 240u);
  EXPECT_EQ(stats->relight_errors(), 0u);
}

TEST_P(ServiceTest, PatchesDescribeTheMesh) {
  const std::string id = UploadReady();
  const DirectSolver direct(BoxScene(), BoxUploadOptions());
  auto chunks = fx_.client().GetPatches(id);
  ASSERT_TRUE(chunks.ok()) << chunks.status().ToString();
  ASSERT_FALSE(chunks->empty());
  uint32_t total = 0;
  double area = 0;
  for (const v1::PatchChunk& c : *chunks) {
    EXPECT_EQ(c.first_patch(), total);
    total += c.count();
    for (float a : c.areas_m2()) area += a;
    EXPECT_EQ(c.corners_size(), 12 * static_cast<int>(c.count()));
  }
  EXPECT_EQ(total, static_cast<uint32_t>(direct.num_patches()));
  EXPECT_NEAR(area, 6.0, 1e-4);  // the unit box's six faces
  EXPECT_EQ((*chunks)[0].patch_vertices_size(), 4 * direct.num_patches());
  EXPECT_EQ((*chunks)[0].surface_names_size(), 6);
  // Per-vertex results cover the vertex map.
  v1::RelightRequest r = GroupRequest(id, 1, 1, 0);
  r.set_per_vertex(true);
  r.add_patch_subset(3);
  r.add_patch_subset(0);
  auto resp = fx_.client().Solve(r);
  ASSERT_TRUE(resp.ok());
  EXPECT_EQ(resp->num_patches(), 2u);
  EXPECT_EQ(resp->vertex_radiosity_size(), (*chunks)[0].vertex_positions_size());
}

TEST_P(ServiceTest, HealthIsServingAndReflectionListsTheService) {
  std::shared_ptr<grpc::Channel> channel =
      GetParam() == Transport::kInProcess
          ? fx_.server().InProcessChannel()
          : grpc::CreateChannel("127.0.0.1:" + std::to_string(fx_.server().port()),
                                grpc::InsecureChannelCredentials());
  auto health = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext hctx;
  grpc::health::v1::HealthCheckRequest hreq;
  grpc::health::v1::HealthCheckResponse hresp;
  ASSERT_TRUE(health->Check(&hctx, hreq, &hresp).ok());
  EXPECT_EQ(hresp.status(), grpc::health::v1::HealthCheckResponse::SERVING);

  // grpc.reflection.v1alpha.ServerReflectionInfo with one request
  // {list_services: ""} (field 7, empty string: bytes 0x3a 0x00), by hand.
  grpc::GenericStub generic(channel);
  grpc::CompletionQueue cq;
  grpc::ClientContext rctx;
  auto call = generic.PrepareCall(
      &rctx, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  void* tag = nullptr;
  bool ok = false;
  auto step = [&](int want) {
    EXPECT_TRUE(cq.Next(&tag, &ok));
    EXPECT_EQ(tag, reinterpret_cast<void*>(static_cast<intptr_t>(want)));
    return ok;
  };
  call->StartCall(reinterpret_cast<void*>(1));
  ASSERT_TRUE(step(1));
  const char request_bytes[] = {0x3a, 0x00};
  grpc::Slice slice(request_bytes, sizeof request_bytes);
  grpc::ByteBuffer request(&slice, 1);
  call->Write(request, reinterpret_cast<void*>(2));
  ASSERT_TRUE(step(2));
  call->WritesDone(reinterpret_cast<void*>(3));
  ASSERT_TRUE(step(3));
  grpc::ByteBuffer response;
  call->Read(&response, reinterpret_cast<void*>(4));
  ASSERT_TRUE(step(4));
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(response.Dump(&slices).ok());
  std::string bytes;
  for (const grpc::Slice& s : slices)
    bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  EXPECT_NE(bytes.find("relight.v1.Relight"), std::string::npos);
  grpc::Status final_status;
  call->Finish(&final_status, reinterpret_cast<void*>(5));
  step(5);
  EXPECT_TRUE(final_status.ok()) << final_status.error_message();
}

TEST_P(ServiceTest, BadUploadsAreRejectedAndNothingIsStored) {
  client::SceneData bad = BoxScene();
  bad.surfaces[2].mutable_reflectance()->set_g(1.0f);
  auto up = fx_.client().Upload(bad, BoxUploadOptions());
  EXPECT_EQ(up.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(up.status().message().find("back"), std::string::npos) << up.status().message();
  client::SceneData oob = BoxScene();
  oob.faces[7] = 99;
  up = fx_.client().Upload(oob, BoxUploadOptions());
  EXPECT_EQ(up.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(up.status().message().find("face 1"), std::string::npos) << up.status().message();
  auto list = fx_.client().ListScenes();
  ASSERT_TRUE(list.ok());
  EXPECT_TRUE(list->empty());
}

INSTANTIATE_TEST_SUITE_P(Transports, ServiceTest,
                         ::testing::Values(Transport::kInProcess, Transport::kTcp), TransportName);

// --- deadlines: a request whose deadline passes while it waits for its
// batch leaves the batch and is never solved ---

class DeadlineTest : public ::testing::TestWithParam<Transport> {};

TEST_P(DeadlineTest, ExpiredRequestLeavesTheBatch) {
  service::ServerOptions o;
  o.batching.window = std::chrono::milliseconds(400);  // a batch opens for 400 ms
  ServerFixture fx(GetParam(), o);
  auto up = fx.client().Upload(BoxScene(), BoxUploadOptions());
  ASSERT_TRUE(up.ok());
  ASSERT_TRUE(fx.client().WaitReady(up->scene_id()).ok());
  const int n = static_cast<int>(up->num_patches());
  auto late =
      fx.client().Solve(DenseRequest(up->scene_id(), 1, n, 1), std::chrono::milliseconds(50));
  EXPECT_EQ(late.status().code(), StatusCode::kDeadlineExceeded) << late.status().ToString();
  // Without a deadline the same request waits out the window and succeeds.
  auto patient = fx.client().Solve(DenseRequest(up->scene_id(), 2, n, 1));
  ASSERT_TRUE(patient.ok()) << patient.status().ToString();
  auto stats = fx.client().GetServerStats();
  EXPECT_EQ(stats->deadline_dropped(), 1u);
  EXPECT_EQ(stats->solve_batches(), 1u);  // only the patient request was solved
}

INSTANTIATE_TEST_SUITE_P(Transports, DeadlineTest,
                         ::testing::Values(Transport::kInProcess, Transport::kTcp), TransportName);

// --- a corrupt stored factor is never served: the scene is recomputed from
// its stored source, automatically, and then served correctly ---

// Flips one byte of the first chunk of factor 0's RFP array in the database.
void CorruptStoredFactor(const std::string& db_path, const std::string& key) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(db_path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(
                db,
                "SELECT chunks.rowid FROM chunks JOIN streams ON streams.id = chunks.stream_id "
                "WHERE streams.scene_key = ?1 AND streams.role = 'factor/0/rfp' AND chunks.seq = 0",
                -1, &st, nullptr),
            SQLITE_OK)
      << sqlite3_errmsg(db);
  sqlite3_bind_text(st, 1, key.c_str(), -1, SQLITE_TRANSIENT);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW) << sqlite3_errmsg(db);
  const sqlite3_int64 rowid = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  sqlite3_blob* blob = nullptr;
  ASSERT_EQ(sqlite3_blob_open(db, "main", "chunks", "data", rowid, 1, &blob), SQLITE_OK);
  unsigned char byte = 0;
  ASSERT_EQ(sqlite3_blob_read(blob, &byte, 1, 100), SQLITE_OK);
  byte ^= 0x10;
  ASSERT_EQ(sqlite3_blob_write(blob, &byte, 1, 100), SQLITE_OK);
  sqlite3_blob_close(blob);
  sqlite3_close(db);
}

TEST(CorruptCacheTest, CorruptFactorIsRecomputedNeverServed) {
  ServerFixture fx(Transport::kInProcess);
  auto up = fx.client().Upload(BoxScene(), BoxUploadOptions());
  ASSERT_TRUE(up.ok());
  ASSERT_TRUE(fx.client().WaitReady(up->scene_id()).ok());
  const DirectSolver direct(BoxScene(), BoxUploadOptions());
  v1::RelightRequest r = DenseRequest(up->scene_id(), 1, direct.num_patches(), 9);
  auto before = fx.client().Solve(r);
  ASSERT_TRUE(before.ok());
  fx.Stop();
  CorruptStoredFactor(fx.options().db_path, up->scene_id());
  fx.Restart();
  auto during = fx.client().Solve(r);
  EXPECT_EQ(during.status().code(), StatusCode::kFailedPrecondition) << during.status().ToString();
  auto ready = fx.client().WaitReady(up->scene_id());
  ASSERT_TRUE(ready.ok()) << ready.status().ToString();
  auto after = fx.client().Solve(r);
  ASSERT_TRUE(after.ok()) << after.status().ToString();
  EXPECT_EQ(client::Radiosity(*after), client::Radiosity(*before));
  EXPECT_EQ(fx.client().GetServerStats()->factorizations(), 1u);
}

// --- memory budget: least recently used factors leave memory and come back
// from the cache on demand ---

TEST(MemoryBudgetTest, EvictedSceneIsReloadedOnDemand) {
  service::ServerOptions o;
  o.scenes.memory_budget_bytes = 1;  // keep only the scene in use resident
  ServerFixture fx(Transport::kInProcess, o);
  auto a = fx.client().Upload(BoxScene(), BoxUploadOptions(0.25));
  auto b = fx.client().Upload(BoxScene(), BoxUploadOptions(0.5));
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_TRUE(fx.client().WaitReady(a->scene_id()).ok());
  ASSERT_TRUE(fx.client().WaitReady(b->scene_id()).ok());
  const DirectSolver direct(BoxScene(), BoxUploadOptions(0.25));
  v1::RelightRequest r = DenseRequest(a->scene_id(), 1, direct.num_patches(), 5);
  for (int round = 0; round < 2; ++round) {
    auto resp = fx.client().Solve(r);  // loads a (evicting b)
    ASSERT_TRUE(resp.ok()) << resp.status().ToString();
    EXPECT_LT(RelativeError(client::Radiosity(*resp), direct.Solve(direct.EmissionOf(r))), 1e-5);
    EXPECT_TRUE(fx.client().GetScene(a->scene_id())->resident());
    EXPECT_FALSE(fx.client().GetScene(b->scene_id())->resident());
    auto other = fx.client().Solve(GroupRequest(b->scene_id(), 2, 1, 1));  // loads b, evicts a
    ASSERT_TRUE(other.ok()) << other.status().ToString();
    EXPECT_FALSE(fx.client().GetScene(a->scene_id())->resident());
  }
  EXPECT_EQ(fx.client().GetServerStats()->resident_scenes(), 1u);
}

// --- token auth ---

class AuthTest : public ::testing::TestWithParam<Transport> {};

TEST_P(AuthTest, TokenIsRequiredAndChecked) {
  service::ServerOptions o;
  o.token = "s3cret-token";
  ServerFixture fx(GetParam(), o);
  auto ok = fx.client().ListScenes();
  EXPECT_TRUE(ok.ok()) << ok.status().ToString();
  auto none = fx.NewClient("");
  EXPECT_EQ(none->ListScenes().status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(none->Upload(BoxScene(), BoxUploadOptions()).status().code(),
            StatusCode::kUnauthenticated);
  auto wrong = fx.NewClient("s3cret-tokem");
  EXPECT_EQ(wrong->ListScenes().status().code(), StatusCode::kUnauthenticated);
  auto longer = fx.NewClient("s3cret-token-and-more");
  EXPECT_EQ(longer->GetServerStats().status().code(), StatusCode::kUnauthenticated);
  auto stream = wrong->OpenRelightStream();
  EXPECT_EQ(stream->Close().code(), StatusCode::kUnauthenticated);
}

INSTANTIATE_TEST_SUITE_P(Transports, AuthTest,
                         ::testing::Values(Transport::kInProcess, Transport::kTcp), TransportName);

// --- TLS, with a self-signed certificate made by the test ---

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(TlsTest, ServesTlsWithASelfSignedCertificate) {
  TempDir dir;
  const std::string key = dir.File("server.key"), cert = dir.File("server.crt");
  const std::string cmd =
      "openssl req -x509 -newkey rsa:2048 -nodes -keyout " + key + " -out " + cert +
      " -days 1 -subj /CN=localhost -addext subjectAltName=DNS:localhost,IP:127.0.0.1"
      " >/dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  service::ServerOptions o;
  o.tls_cert_pem = ReadAll(cert);
  o.tls_key_pem = ReadAll(key);
  o.token = "tls-token";
  ServerFixture fx(Transport::kTcp, o);
  const std::string address = "127.0.0.1:" + std::to_string(fx.server().port());
  client::ConnectOptions c;
  c.address = address;
  c.tls = true;
  c.root_cert_pem = o.tls_cert_pem;
  c.tls_server_name = "localhost";
  c.token = "tls-token";
  auto tls_client = client::Client::Connect(c);
  auto up = tls_client->Upload(BoxScene(), BoxUploadOptions());
  ASSERT_TRUE(up.ok()) << up.status().ToString();
  ASSERT_TRUE(tls_client->WaitReady(up->scene_id()).ok());
  // Plaintext to a TLS port fails; so does TLS that does not trust the cert.
  client::ConnectOptions plain;
  plain.address = address;
  plain.token = "tls-token";
  EXPECT_EQ(client::Client::Connect(plain)->ListScenes().status().code(), StatusCode::kUnavailable);
  client::ConnectOptions untrusted = c;
  untrusted.root_cert_pem = "";
  auto untrusted_status = client::Client::Connect(untrusted)->ListScenes().status();
  EXPECT_EQ(untrusted_status.code(), StatusCode::kUnavailable) << untrusted_status.ToString();
}

TEST(ServerOptionsTest, PlaintextOnRemoteAddressIsRefused) {
  EXPECT_TRUE(service::IsLoopbackAddress("127.0.0.1:50051"));
  EXPECT_TRUE(service::IsLoopbackAddress("localhost:1"));
  EXPECT_TRUE(service::IsLoopbackAddress("[::1]:50051"));
  EXPECT_FALSE(service::IsLoopbackAddress("0.0.0.0:50051"));
  EXPECT_FALSE(service::IsLoopbackAddress("[::]:50051"));
  service::ServerOptions o;
  o.listen_address = "0.0.0.0:0";
  TempDir dir;
  o.db_path = dir.File("x.db");
  auto s = service::RelightServer::Create(o);
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
}

// Issue #16: gRPC's default SO_REUSEPORT let a second server bind a taken
// port, and the kernel split new connections between the two, so a client
// saw "unknown scene" on every other request.
TEST(ServerOptionsTest, TakenPortIsRefusedAndTheFirstServerKeepsServing) {
  ServerFixture first(Transport::kTcp);
  const std::string address = "127.0.0.1:" + std::to_string(first.server().port());
  service::ServerOptions o;
  o.listen_address = address;
  TempDir dir;
  o.db_path = dir.File("second.db");
  o.store_sync = false;
  auto second = service::RelightServer::Create(o);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), StatusCode::kUnavailable) << second.status().ToString();
  EXPECT_NE(second.status().message().find("cannot listen on " + address), std::string::npos)
      << second.status().ToString();
  EXPECT_NE(second.status().message().find("already in use"), std::string::npos)
      << second.status().ToString();
  // Every new connection reaches the first server (and its scenes).
  auto up = first.client().Upload(BoxScene(), BoxUploadOptions(0.5));
  ASSERT_TRUE(up.ok()) << up.status().ToString();
  for (int i = 0; i < 4; ++i) {
    auto scene = first.NewClient()->GetScene(up->scene_id());
    EXPECT_TRUE(scene.ok()) << "connection " << i << ": " << scene.status().ToString();
  }
}

}  // namespace
}  // namespace relight::testing
