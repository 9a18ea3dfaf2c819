// The calculation commands of the relight CLI (`illuminance`, `grid`) run
// in-process against a fake Relight service on loopback: which RPCs they
// make and in what order (a point set is looked up before it is stored, and
// stored once), what they write and print, and their exit codes. The fake
// answers illuminance as a known function of each point's position, so the
// CSV can be checked row by row; the real server's physics is
// cli_e2e_test.py's.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>

#include "client/cli/commands.h"
#include "relight/v1/relight.grpc.pb.h"
#include "tests/support/temp_dir.h"

namespace relight::cli {
namespace {

using relight::testing::TempDir;

constexpr const char* kScene = "0123456789abcdef0123456789abcdef";

// Illuminance the fake gives a point at (x, y, z).
float FakeLux(double x, double y, double z) { return static_cast<float>(100 + 10 * x + y + z); }

class FakeRelight final : public v1::Relight::Service {
 public:
  grpc::Status GetScene(grpc::ServerContext*, const v1::GetSceneRequest* req,
                        v1::SceneStatus* out) override {
    std::lock_guard<std::mutex> lock(mu_);
    ++calls_;
    if (req->scene_id() != kScene) {
      return grpc::Status(grpc::StatusCode::NOT_FOUND, "no scene " + req->scene_id());
    }
    out->set_scene_id(kScene);
    out->set_state(v1::READY);
    out->set_num_patches(1);
    return grpc::Status::OK;
  }

  grpc::Status GetCalculations(grpc::ServerContext*, const v1::GetCalculationsRequest* req,
                               v1::CalculationsStatus* out) override {
    std::lock_guard<std::mutex> lock(mu_);
    ++calls_;
    ++gets_;
    out->set_scene_id(req->scene_id());
    for (const auto& [name, o] : objects_) {
      v1::CalcObjectStatus* s = out->add_objects();
      *s = o;
      if (!req->include_points()) {
        s->clear_positions_m();
        s->clear_normals();
        s->clear_areas_m2();
        s->clear_cells();
        if (s->object().has_points()) s->mutable_object()->mutable_points()->Clear();
      }
    }
    return grpc::Status::OK;
  }

  grpc::Status UpdateCalculations(grpc::ServerContext*, const v1::UpdateCalculationsRequest* req,
                                  v1::CalculationsStatus* out) override {
    std::lock_guard<std::mutex> lock(mu_);
    ++calls_;
    for (const std::string& name : req->remove()) {
      if (objects_.erase(name) == 0) {
        return grpc::Status(grpc::StatusCode::NOT_FOUND, "no calculation object " + name);
      }
    }
    for (const v1::CalcObject& o : req->put()) {
      ++puts_;
      last_put_ = o;
      v1::CalcObjectStatus s;
      *s.mutable_object() = o;
      if (o.has_points()) {
        *s.mutable_positions_m() = o.points().positions_m();
        *s.mutable_normals() = o.points().normals();
        s.set_num_points(static_cast<uint32_t>(o.points().positions_m_size() / 3));
      } else if (o.has_workplane()) {
        // z up, the rectangle given, the spacing given: enough for the CLI.
        const v1::WorkPlane& w = o.workplane();
        if (w.area_size() != 4 || o.spacing_m() <= 0) {
          return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "fake: area and spacing");
        }
        const double p = o.spacing_m();
        const int nu = static_cast<int>(std::ceil((w.area(2) - w.area(0)) / p - 1e-9));
        const int nv = static_cast<int>(std::ceil((w.area(3) - w.area(1)) / p - 1e-9));
        const double cu = (w.area(2) - w.area(0)) / nu, cv = (w.area(3) - w.area(1)) / nv;
        s.set_nu(static_cast<uint32_t>(nu));
        s.set_nv(static_cast<uint32_t>(nv));
        s.set_cell_u_m(cu);
        s.set_cell_v_m(cv);
        s.set_spacing_m(p);
        s.set_area_m2(nu * cu * nv * cv);
        s.mutable_origin_m()->set_x(w.area(0));
        s.mutable_origin_m()->set_y(w.area(1));
        s.mutable_origin_m()->set_z(w.height_m());
        s.mutable_u_dir()->set_x(1);
        s.mutable_v_dir()->set_y(1);
        for (int iv = 0; iv < nv; ++iv) {
          for (int iu = 0; iu < nu; ++iu) {
            for (double c :
                 {w.area(0) + (iu + 0.5) * cu, w.area(1) + (iv + 0.5) * cv, w.height_m()})
              s.add_positions_m(c);
            for (double c : {0.0, 0.0, 1.0}) s.add_normals(c);
            s.add_areas_m2(cu * cv);
            s.add_cells(static_cast<uint32_t>(iv * nu + iu));
          }
        }
        s.set_num_points(static_cast<uint32_t>(nu * nv));
        s.set_gather_s(0.5);
        s.set_pairs(1234);
        s.set_patches_seen(7);
      }
      objects_[o.name()] = s;
      *out->add_objects() = s;
    }
    out->set_recomputed(static_cast<uint32_t>(req->put_size()));
    return grpc::Status::OK;
  }

  grpc::Status Solve(grpc::ServerContext*, const v1::RelightRequest* req,
                     v1::RelightResponse* out) override {
    std::lock_guard<std::mutex> lock(mu_);
    ++calls_;
    last_solve_ = *req;
    if (req->has_groups()) {
      for (const auto& [name, level] : req->groups().scales()) {
        if (name != "desk_lights") {
          return grpc::Status(grpc::StatusCode::NOT_FOUND, "unknown emitter group " + name);
        }
      }
    }
    const float scale =
        req->has_groups() ? req->groups().scales().at("desk_lights").r() : 1.0f;  // own: 1
    for (uint32_t p : req->patch_subset()) {
      (void)p;
      for (int c = 0; c < 3; ++c) out->add_radiosity(1.0f);
    }
    out->set_num_patches(static_cast<uint32_t>(req->patch_subset_size()));
    for (const std::string& name : req->calculations()) {
      auto it = objects_.find(name);
      if (it == objects_.end()) {
        return grpc::Status(grpc::StatusCode::NOT_FOUND, "no calculation object " + name);
      }
      const v1::CalcObjectStatus& o = it->second;
      v1::CalcResult* r = out->add_calculations();
      r->set_name(name);
      double sum = 0, lo = 1e30, hi = -1e30;
      const int n = o.positions_m_size() / 3;
      for (int k = 0; k < n; ++k) {
        const float e = scale * FakeLux(o.positions_m(3 * k), o.positions_m(3 * k + 1),
                                        o.positions_m(3 * k + 2));
        r->add_lux(e);
        r->add_lux_direct(0.75f * e);
        for (int c = 0; c < 3; ++c) r->add_e(e);
        sum += e;
        lo = std::min(lo, static_cast<double>(e));
        hi = std::max(hi, static_cast<double>(e));
      }
      v1::IlluminanceStats* st = r->mutable_stats();
      st->set_em(sum / n);
      st->set_emin(lo);
      st->set_emax(hi);
      st->set_u0(lo / (sum / n));
    }
    return grpc::Status::OK;
  }

  int calls() {
    std::lock_guard<std::mutex> lock(mu_);
    return calls_;
  }
  int puts() {
    std::lock_guard<std::mutex> lock(mu_);
    return puts_;
  }
  int gets() {
    std::lock_guard<std::mutex> lock(mu_);
    return gets_;
  }
  v1::CalcObject last_put() {
    std::lock_guard<std::mutex> lock(mu_);
    return last_put_;
  }
  v1::RelightRequest last_solve() {
    std::lock_guard<std::mutex> lock(mu_);
    return last_solve_;
  }

 private:
  std::mutex mu_;
  std::map<std::string, v1::CalcObjectStatus> objects_;
  int calls_ = 0, puts_ = 0, gets_ = 0;
  v1::CalcObject last_put_;
  v1::RelightRequest last_solve_;
};

class CalculationsCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    b.RegisterService(&fake_);
    server_ = b.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    ASSERT_GT(port_, 0);
  }
  void TearDown() override { server_->Shutdown(); }

  struct Run {
    int code;
    std::string out;
  };
  // Runs `relight --server ADDR ARGS...`; standard output captured.
  Run Cli(std::vector<std::string> args) {
    args.insert(args.begin(), {"--server", "127.0.0.1:" + std::to_string(port_)});
    ::testing::internal::CaptureStdout();
    const int code = RunCli(args);
    std::fflush(stdout);
    return {code, ::testing::internal::GetCapturedStdout()};
  }

  static std::string LastLine(const std::string& text) {
    std::string t = text;
    while (!t.empty() && t.back() == '\n') t.pop_back();
    return t.substr(t.rfind('\n') == std::string::npos ? 0 : t.rfind('\n') + 1);
  }

  static std::string ReadAll(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }

  FakeRelight fake_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  TempDir dir_;
};

TEST_F(CalculationsCliTest, PointsAreStoredOnceByContentAndAnsweredInOrder) {
  const std::string pts = dir_.Write("p.csv", "x,y,z,nx,ny,nz\n1,2,0.5,0,0,1\n0.25,0,3,1,0,0\n");
  const std::string out = dir_.File("e.csv");
  Run r = Cli({"illuminance", kScene, "--points", pts, "-o", out});
  ASSERT_EQ(r.code, kExitOk);
  EXPECT_EQ(fake_.puts(), 1);
  const v1::CalcObject put = fake_.last_put();
  EXPECT_EQ(put.name().rfind("points-", 0), 0u);
  EXPECT_EQ(put.name().size(), 7u + 16u);
  ASSERT_EQ(put.points().positions_m_size(), 6);
  EXPECT_EQ(put.points().positions_m(3), 0.25);
  // The relight: own emission, one patch of radiosity, the object asked for.
  const v1::RelightRequest solve = fake_.last_solve();
  EXPECT_TRUE(solve.has_own());
  EXPECT_EQ(solve.patch_subset_size(), 1);
  ASSERT_EQ(solve.calculations_size(), 1);
  EXPECT_EQ(solve.calculations(0), put.name());
  // 100 + 10 x + y + z: 112.5 and 105.5; direct 3/4 of it.
  EXPECT_EQ(ReadAll(out),
            "x,y,z,e_direct,e_indirect,e,e_r,e_g,e_b\n"
            "1,2,0.5,84.375,28.125,112.5,112.5,112.5,112.5\n"
            "0.25,0,3,79.125,26.375,105.5,105.5,105.5,105.5\n");
  EXPECT_EQ(LastLine(r.out), "Em=109 Emin=105.5 Emax=112.5 U0=0.96789");
  EXPECT_EQ(r.out, LastLine(r.out) + "\n") << "only the statistics on standard output";
  // Again: found by name, not stored again.
  const int gets = fake_.gets();
  r = Cli({"illuminance", kScene, "--points", pts, "-o", out});
  ASSERT_EQ(r.code, kExitOk);
  EXPECT_EQ(fake_.puts(), 1);
  EXPECT_EQ(fake_.gets(), gets + 1);
  // Levels: GroupEmission scales, as solve --circuit builds them.
  r = Cli({"illuminance", kScene, "--points", pts, "--circuit", "desk_lights=0.5", "-o", out});
  ASSERT_EQ(r.code, kExitOk);
  EXPECT_EQ(fake_.last_solve().groups().scales().at("desk_lights").g(), 0.5f);
  EXPECT_EQ(LastLine(r.out), "Em=54.5 Emin=52.75 Emax=56.25 U0=0.96789");
  EXPECT_EQ(Cli({"illuminance", kScene, "--points", pts, "--group", "other=1", "-o", out}).code,
            kExitNotFound);
}

TEST_F(CalculationsCliTest, BadPointFilesAndFlagsNeverReachTheServer) {
  const std::string bad = dir_.Write("bad.csv", "x,y,z,nx,ny,nz\n1,2,3,0,0,1\n1,2,x,0,0,1\n");
  EXPECT_EQ(Cli({"illuminance", kScene, "--points", bad, "-o", dir_.File("o.csv")}).code,
            kExitLocalFile);
  EXPECT_EQ(
      Cli({"illuminance", kScene, "--points", dir_.File("absent.csv"), "-o", dir_.File("o.csv")})
          .code,
      kExitLocalFile);
  EXPECT_EQ(
      Cli({"illuminance", kScene, "--points", bad, "--circuit", "a", "-o", dir_.File("o.csv")})
          .code,
      kExitUsage);
  EXPECT_EQ(Cli({"illuminance", kScene, "--points", bad}).code, kExitUsage);
  EXPECT_EQ(Cli({"illuminance", kScene, "--points", bad, "-o", dir_.File("o.png")}).code,
            kExitUsage);
  EXPECT_EQ(
      Cli({"illuminance", kScene, "--points", bad, "--grid", "g", "-o", dir_.File("o.csv")}).code,
      kExitUsage);
  EXPECT_EQ(Cli({"illuminance", kScene, "-o", dir_.File("o.csv")}).code, kExitUsage);
  EXPECT_EQ(Cli({"grid", kScene, "add", "--workplane", "0.8"}).code, kExitUsage);
  EXPECT_EQ(Cli({"grid", kScene, "add", "--name", "n"}).code, kExitUsage);
  EXPECT_EQ(Cli({"grid", kScene, "add", "--workplane", "high", "--name", "n"}).code, kExitUsage);
  EXPECT_EQ(Cli({"grid", kScene, "add", "--workplane", "1", "--up", "-z", "--name", "n"}).code,
            kExitUsage);
  EXPECT_EQ(
      Cli({"grid", kScene, "add", "--workplane", "1", "--area", "1,1,0,2", "--name", "n"}).code,
      kExitUsage);
  EXPECT_EQ(Cli({"grid", kScene, "add", "--workplane", "1", "--spacing", "0", "--name", "n"}).code,
            kExitUsage);
  EXPECT_EQ(Cli({"grid", kScene, "list", "--spacing", "1"}).code, kExitUsage);
  EXPECT_EQ(Cli({"grid", kScene, "drop", "--name", "n"}).code, kExitUsage);
  EXPECT_EQ(Cli({"grid", kScene}).code, kExitUsage);
  EXPECT_EQ(fake_.calls(), 0);
  EXPECT_FALSE(std::filesystem::exists(dir_.File("o.csv")));
}

TEST_F(CalculationsCliTest, GridsAreAddedListedPlottedAndRemoved) {
  Run r = Cli({"grid", kScene, "add", "--workplane", "0.8", "--area", "0,0,2,1", "--spacing",
               "0.25", "--name", "desk"});
  ASSERT_EQ(r.code, kExitOk);
  EXPECT_EQ(r.out.rfind("grid desk: 32 points, 8 x 4 cells of 0.25 x 0.25 m (spacing 0.25 m, 2 "
                        "m^2) in ",
                        0),
            0u)
      << r.out;
  const v1::CalcObject put = fake_.last_put();
  EXPECT_EQ(put.workplane().up(), v1::UP_Z);
  EXPECT_EQ(put.spacing_m(), 0.25);
  EXPECT_EQ(put.workplane().height_m(), 0.8);
  r = Cli({"grid", kScene, "list"});
  ASSERT_EQ(r.code, kExitOk);
  EXPECT_NE(r.out.find("desk  workplane      32       0.25        2  8x4    z=0.8:0,0,2,1\n"),
            std::string::npos)
      << r.out;

  const std::string csv = dir_.File("desk.csv");
  r = Cli({"illuminance", kScene, "--grid", "desk", "-o", csv});
  ASSERT_EQ(r.code, kExitOk);
  const std::string text = ReadAll(csv);
  EXPECT_EQ(text.rfind("x,y,z,e_direct,e_indirect,e,e_r,e_g,e_b\n0.125,0.125,0.8,", 0), 0u) << text;
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 33);
  EXPECT_EQ(LastLine(r.out).rfind("Em=", 0), 0u);

  const std::string png = dir_.File("desk.png");
  r = Cli({"illuminance", kScene, "--grid", "desk", "-o", png});
  ASSERT_EQ(r.code, kExitOk);
  const std::string bytes = ReadAll(png);
  ASSERT_GT(bytes.size(), 24u);
  EXPECT_EQ(bytes.substr(1, 3), "PNG");
  auto be32 = [&](std::size_t at) {
    return (static_cast<uint32_t>(static_cast<uint8_t>(bytes[at])) << 24) |
           (static_cast<uint32_t>(static_cast<uint8_t>(bytes[at + 1])) << 16) |
           (static_cast<uint32_t>(static_cast<uint8_t>(bytes[at + 2])) << 8) |
           static_cast<uint32_t>(static_cast<uint8_t>(bytes[at + 3]));
  };
  // 8 x 4 cells of 48 px: a 384 x 192 map; the legend sets the height.
  EXPECT_EQ(be32(20), 10u + 14 + 8 + 200 + 8 + 14 + 10);
  EXPECT_GE(be32(16), 10u + 384 + 150 + 10);
  EXPECT_FALSE(std::filesystem::exists(png + ".tmp"));

  // Unknown names: exit 4, nothing written.
  EXPECT_EQ(Cli({"illuminance", kScene, "--grid", "hall", "-o", dir_.File("hall.csv")}).code,
            kExitNotFound);
  EXPECT_FALSE(std::filesystem::exists(dir_.File("hall.csv")));
  EXPECT_EQ(Cli({"illuminance", "f00", "--grid", "desk", "-o", dir_.File("x.csv")}).code,
            kExitNotFound);
  // A point set has no plot.
  const std::string pts = dir_.Write("p.csv", "x,y,z,nx,ny,nz\n1,2,0.5,0,0,1\n");
  ASSERT_EQ(Cli({"illuminance", kScene, "--points", pts, "-o", dir_.File("p_out.csv")}).code,
            kExitOk);
  EXPECT_EQ(
      Cli({"illuminance", kScene, "--grid", fake_.last_put().name(), "-o", dir_.File("p.png")})
          .code,
      kExitUsage);
  EXPECT_EQ(
      Cli({"illuminance", kScene, "--grid", fake_.last_put().name(), "-o", dir_.File("p2.csv")})
          .code,
      kExitOk);

  ASSERT_EQ(Cli({"grid", kScene, "remove", "--name", "desk"}).code, kExitOk);
  EXPECT_EQ(Cli({"grid", kScene, "list"}).out.find("desk"), std::string::npos);
  EXPECT_EQ(Cli({"grid", kScene, "remove", "--name", "desk"}).code, kExitNotFound);
}

TEST_F(CalculationsCliTest, UpYSwapsTheAreaIntoPlanCoordinates) {
  ASSERT_EQ(Cli({"grid", kScene, "add", "--workplane", "0.1", "--up", "y", "--area", "0,1,4,3",
                 "--spacing", "0.5", "--name", "floor"})
                .code,
            kExitOk);
  const v1::CalcObject put = fake_.last_put();
  EXPECT_EQ(put.workplane().up(), v1::UP_Y);
  ASSERT_EQ(put.workplane().area_size(), 4);
  EXPECT_EQ(put.workplane().area(0), 1);  // z0
  EXPECT_EQ(put.workplane().area(1), 0);  // x0
  EXPECT_EQ(put.workplane().area(2), 3);  // z1
  EXPECT_EQ(put.workplane().area(3), 4);  // x1
  EXPECT_NE(Cli({"grid", kScene, "list"}).out.find("y=0.1:0,1,4,3"), std::string::npos);
}

}  // namespace
}  // namespace relight::cli
