// relight-mpi against the single-process engine: the real mpirun, two ranks
// on a 1 x 2 grid (oversubscribed, one BLAS thread each), real ScaLAPACK and
// Embree, on a small closed room with three distinct channels, black
// patches (in every channel, and in blue only), two emitter groups (one of
// them a black emitter). The distributed factor and group responses must
// equal RadiositySystem's and the service's (BuildServedScene) to 1e-5 of
// their largest magnitude in float; a failing or killed rank must fail the
// job with nothing written.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "server/engine/form_factors.h"
#include "server/engine/mesher.h"
#include "server/engine/radiosity_system.h"
#include "server/engine/scene_file.h"
#include "server/mpi/result_files.h"
#include "server/service/served_scene.h"
#include "tests/support/temp_dir.h"

namespace relight::mpi {
namespace {

constexpr double kMaxEdgeM = 0.3;
constexpr int kBlock = 32;  // many blocks per rank at n ~ 400
// The failure cases need no accuracy: a coarser mesh (~200 patches, still
// a few blocks per rank) keeps them cheap under the sanitizers.
constexpr const char* kCoarse = " --max-edge 0.5";

struct MpiRun {
  int exit_code = -1;
  std::string output;  // stdout and stderr of mpirun
};

// mpirun -np 2 relight-mpi ARGS: the scene and mesh flags of every case,
// then `args`.
MpiRun RunMpi(const std::string& args) {
  // Root (CI containers) needs OpenMPI's consent; shared memory only; no
  // cross-memory attach (ptrace is restricted in containers).
  setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 0);
  setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 0);
  setenv("OMPI_MCA_btl", "self,vader", 0);
  setenv("OMPI_MCA_btl_vader_single_copy_mechanism", "none", 0);
  // Each job its own session directory: two mpiruns starting at once (CTest
  // runs these cases in parallel) both create /tmp/ompi.HOST.UID, and the
  // loser's orte_init fails with "File exists" (seen in CI).
  const testing::TempDir session;
  const std::string command = std::string(RELIGHT_MPIEXEC) + " --mca orte_tmpdir_base " +
                              session.path() + " -np 2 --oversubscribe -x OPENBLAS_NUM_THREADS=1 " +
                              RELIGHT_MPI_BINARY + " --scene " + RELIGHT_MPI_TEST_SCENE +
                              " --max-edge " + std::to_string(kMaxEdgeM) + " --block " +
                              std::to_string(kBlock) + " " + args + " 2>&1";
  MpiRun run;
  std::FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return run;
  char buf[4096];
  std::size_t got = 0;
  while ((got = std::fread(buf, 1, sizeof(buf), pipe)) > 0) run.output.append(buf, got);
  const int status = pclose(pipe);
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return run;
}

// The single-process pipeline on the same scene and mesh, as relightd runs
// it (scene_manager.cc, RunPipeline): form factors, RadiositySystem::Build,
// BuildServedScene for the group responses.
std::shared_ptr<const service::ServedScene> SingleProcess(engine::Scalar scalar) {
  StatusOr<engine::Scene> scene = engine::LoadSceneFile(RELIGHT_MPI_TEST_SCENE);
  EXPECT_TRUE(scene.ok()) << scene.status().ToString();
  EXPECT_TRUE(engine::ValidateScene(*scene).ok());
  StatusOr<engine::Mesh> mesh = engine::MeshScene(*scene, {.max_edge_m = kMaxEdgeM});
  EXPECT_TRUE(mesh.ok()) << mesh.status().ToString();
  StatusOr<engine::SymmetricCoupling> g = engine::ComputeCoupling(*scene, *mesh);
  EXPECT_TRUE(g.ok()) << g.status().ToString();
  const int n = mesh->num_patches();
  std::vector<double> area(static_cast<std::size_t>(n));
  std::vector<engine::Rgb> rho(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const engine::Patch& p = mesh->patches[static_cast<std::size_t>(i)];
    area[static_cast<std::size_t>(i)] = p.area_m2;
    rho[static_cast<std::size_t>(i)] =
        scene->surfaces[static_cast<std::size_t>(p.surface)].reflectance;
  }
  StatusOr<engine::RadiositySystem> system =
      engine::RadiositySystem::Build({area, rho, &*g}, {scalar});
  EXPECT_TRUE(system.ok()) << system.status().ToString();
  StatusOr<std::shared_ptr<const service::ServedScene>> served = service::BuildServedScene(
      "room", "room", scene->surfaces, std::move(*mesh),
      std::make_shared<const engine::RadiositySystem>(std::move(*system)), std::nullopt);
  EXPECT_TRUE(served.ok()) << served.status().ToString();
  return *served;
}

// max |a - b| / max |b|.
template <typename A, typename B>
double RelativeDifference(const std::vector<A>& a, const std::vector<B>& b) {
  EXPECT_EQ(a.size(), b.size());
  double diff = 0, scale = 0;
  for (std::size_t k = 0; k < std::min(a.size(), b.size()); ++k) {
    diff = std::max(diff, std::abs(static_cast<double>(a[k]) - static_cast<double>(b[k])));
    scale = std::max(scale, std::abs(static_cast<double>(b[k])));
  }
  return scale > 0 ? diff / scale : diff;
}

template <typename T>
void ExpectEqualsSingleProcess(engine::Scalar scalar, const std::string& extra, double tolerance) {
  testing::TempDir tmp;
  const std::string out = tmp.File("result");
  const MpiRun run = RunMpi("--out " + out + " " + extra);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  std::printf("%s", run.output.c_str());
  StatusOr<MpiResult> result = ReadManifest(out);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  const std::shared_ptr<const service::ServedScene> single = SingleProcess(scalar);
  const engine::RadiositySystem& system = *single->system;
  const int n = single->num_patches();
  ASSERT_EQ(result->num_patches, n);
  ASSERT_EQ(result->scalar, scalar);
  EXPECT_EQ(result->nprow * result->npcol, 2);

  // The channels and their factors.
  const engine::AssemblyReport& report = system.report();
  ASSERT_EQ(result->num_factors, 3);
  ASSERT_EQ(result->num_factors, report.num_factors);
  EXPECT_EQ(result->channel_factor, report.channel_factor);
  EXPECT_EQ(result->factor_active, report.factor_active_patches);
  const auto* systems = [&] {
    if constexpr (std::is_same_v<T, float>) {
      return system.float_systems();
    } else {
      return system.double_systems();
    }
  }();
  ASSERT_NE(systems, nullptr);
  for (int k = 0; k < result->num_factors; ++k) {
    const engine::ChannelSystem<T>& sys = (*systems)[static_cast<std::size_t>(k)];
    ASSERT_LT(sys.active.size(), static_cast<std::size_t>(n))
        << "factor " << k << " has no black patch";
    StatusOr<std::vector<T>> dense = ReadFactorDense<T>(out, *result, k);
    ASSERT_TRUE(dense.ok()) << dense.status().ToString();
    const std::size_t un = static_cast<std::size_t>(n);
    // Active rows and columns: L of the single-process factor.
    std::vector<T> distributed, reference;
    for (std::size_t b = 0; b < sys.active.size(); ++b) {
      for (std::size_t a = b; a < sys.active.size(); ++a) {
        distributed.push_back((*dense)[static_cast<std::size_t>(sys.active[a]) +
                                       static_cast<std::size_t>(sys.active[b]) * un]);
        reference.push_back(sys.factor.Get(static_cast<int>(a), static_cast<int>(b)));
      }
    }
    const double diff = RelativeDifference(distributed, reference);
    std::printf("factor %d: %zu active patches, relative difference %.3g\n", k, sys.active.size(),
                diff);
    EXPECT_LE(diff, tolerance) << "factor " << k;
    // Passive patches: unit rows and columns, decoupled.
    for (int32_t p : sys.passive) {
      const std::size_t up = static_cast<std::size_t>(p);
      EXPECT_EQ((*dense)[up + up * un], T(1)) << "passive patch " << p;
      for (std::size_t i = 0; i < un; ++i) {
        if (i == up) continue;
        if (i > up) {
          EXPECT_EQ((*dense)[i + up * un], T(0)) << "(" << i << ", " << p << ")";
        } else {
          EXPECT_EQ((*dense)[up + i * un], T(0)) << "(" << p << ", " << i << ")";
        }
      }
    }
  }

  // The group responses, as the service computes and serves them.
  ASSERT_EQ(result->group_names, single->group_names);
  ASSERT_EQ(result->group_names.size(), 2u);
  StatusOr<std::vector<std::vector<float>>> responses = ReadResponses(out, *result);
  ASSERT_TRUE(responses.ok()) << responses.status().ToString();
  for (std::size_t g = 0; g < single->group_names.size(); ++g) {
    const double diff = RelativeDifference((*responses)[g], single->group_responses[g]);
    std::printf("group %s: relative difference %.3g\n", single->group_names[g].c_str(), diff);
    EXPECT_LE(diff, tolerance) << "group " << single->group_names[g];
  }
}

TEST(MpiBackendTest, FloatFactorAndResponsesEqualSingleProcess) {
  ExpectEqualsSingleProcess<float>(engine::Scalar::kFloat, "", 1e-5);
}

TEST(MpiBackendTest, DoubleFactorAndResponsesEqualSingleProcess) {
  // Responses are float either way (as the service stores them).
  ExpectEqualsSingleProcess<double>(engine::Scalar::kDouble, "--double", 1e-6);
}

TEST(MpiBackendTest, RankKilledMidFactorizationFailsTheJobCleanly) {
  // Rank 1 dies by SIGKILL while rank 0 is inside pspotrf of the last
  // channel, waiting for it: mpirun must end the job with a failure, and no
  // result directory may appear.
  testing::TempDir tmp;
  const std::string out = tmp.File("result");
  const MpiRun run = RunMpi("--out " + out + kCoarse + " --inject-fault 1:factor:kill");
  std::printf("%s", run.output.c_str());
  EXPECT_NE(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("SIGKILL at factor"), std::string::npos) << run.output;
  EXPECT_FALSE(std::filesystem::exists(out));
}

TEST(MpiBackendTest, FailingRankNamesItselfAndTheReasonAndWritesNothing) {
  // An I/O failure on rank 1 while writing its factor file: every rank
  // stops, rank 0 names rank 1 and the reason, and neither the result nor
  // its temporary directory stays behind.
  testing::TempDir tmp;
  const std::string out = tmp.File("result");
  const MpiRun run = RunMpi("--out " + out + kCoarse + " --inject-fault 1:write:status");
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("FAILED: INTERNAL: rank 1: injected fault at write"), std::string::npos)
      << run.output;
  EXPECT_FALSE(std::filesystem::exists(out));
  EXPECT_FALSE(std::filesystem::exists(out + ".tmp"));
}

TEST(MpiBackendTest, ExistingOutputIsRefused) {
  testing::TempDir tmp;
  const MpiRun run = RunMpi("--out " + tmp.path() + kCoarse);
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("already exists"), std::string::npos) << run.output;
}

}  // namespace
}  // namespace relight::mpi
