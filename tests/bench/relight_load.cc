// relight-load: the serving benchmark. A C++ client over loopback TCP against
// a relightd (given with --server, or started in this process with --spawn on
// a fresh database in a temporary directory).
//
//   relight-load [--server ADDR | --spawn] [--token-file F] [--patches N]
//                [--seconds S] [--streams K] [--quick] [--json FILE]
//                [--phases P[,P...]] [--ready-only]
//
// It uploads the built-in Cornell box at N patches, with three more emitter
// groups (the red and green walls and the floor made faintly emissive) so
// group requests combine 4 groups, waits for READY with a progress line, then
// measures, each for S seconds:
//   dense_1     one stream, one request in flight, dense emission: relights/s
//   dense_K     K streams at once: relights/s, and the ratio to dense_1
//   groups_1    one stream of group-scale requests (the fast path): relights/s
//   single      one dense relight, end to end, against the engine's own solve
//               time plus the payload transfer time measured in the same run
// with p50/p99 latencies. --phases P,... runs only those; two more run only
// when named there:
//   luminaires_1  one stream of circuit-level requests after a layout of 8
//                 luminaires on 4 circuits (the fast path, like groups_1)
//   echo_1        gRPC alone (grpc_echo.h): messages of groups_1's sizes on a
//                 callback-API stream, the floor groups_1 is read against
// Before the phases it reports the pipeline: READY time, each stage's time,
// how far the server's ETA was from the time that turned out to be left
// (worst over the samples after the first 10% of each stage), and with
// --spawn the process's peak RSS. --ready-only stops there (the scale runs of
// docs/scale.md).
// The JSON object's keys are in docs/benchmark.md (section "serving").
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

#include "client/cli/scene_source.h"
#include "client/client.h"
#include "server/common/log.h"
#include "server/service/server.h"
#include "tests/bench/grpc_echo.h"
#include "tests/bench/json_writer.h"

namespace relight::bench {
namespace {

using Clock = std::chrono::steady_clock;

struct Flags {
  std::string server;
  bool spawn = false;
  std::string token_file;
  int patches = 8000;
  double seconds = 10;
  int streams = 8;
  int batch_window_us = -1;  // --spawn: the server's batching window (-1: default)
  std::string json_path;
  bool soak = false;        // --soak: the bounded load run instead of the phases
  bool ready_only = false;  // --ready-only: upload, wait for READY, report the pipeline
  int requests = 0;         // --soak: requests per stream (0: --seconds decides)
  int in_flight = 4;        // --soak: requests each stream keeps in flight
  // --phases: the phases to run, by their JSON names (when unset, the four
  // of a plain run; luminaires_1 and echo_1 run only when named).
  std::vector<std::string> phases;
  bool Runs(const std::string& phase) const {
    if (phases.empty()) return phase != "luminaires_1" && phase != "echo_1";
    return std::find(phases.begin(), phases.end(), phase) != phases.end();
  }
};

[[noreturn]] void Usage(const std::string& why) {
  std::fprintf(stderr,
               "relight-load: %s\n"
               "usage: relight-load [--server ADDR | --spawn] [--token-file F] [--patches N]\n"
               "                    [--seconds S] [--streams K] [--quick] [--json FILE]\n"
               "                    [--batch-window-us US]   (with --spawn)\n"
               "                    [--phases P[,P...]]   (dense_1 dense_k groups_1 "
               "luminaires_1 echo_1 single)\n"
               "                    [--soak [--requests M] [--in-flight W]]  (N = --streams)\n"
               "                    [--ready-only]\n",
               why.c_str());
  std::exit(2);
}

Flags ParseFlags(int argc, char** argv) {
  Flags f;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) Usage("missing value for " + a);
      return argv[++i];
    };
    if (a == "--server")
      f.server = value();
    else if (a == "--spawn")
      f.spawn = true;
    else if (a == "--token-file")
      f.token_file = value();
    else if (a == "--patches")
      f.patches = std::atoi(value().c_str());
    else if (a == "--seconds")
      f.seconds = std::atof(value().c_str());
    else if (a == "--streams")
      f.streams = std::atoi(value().c_str());
    else if (a == "--json")
      f.json_path = value();
    else if (a == "--batch-window-us")
      f.batch_window_us = std::atoi(value().c_str());
    else if (a == "--phases") {
      std::stringstream list(value());
      for (std::string p; std::getline(list, p, ',');) {
        if (p != "dense_1" && p != "dense_k" && p != "groups_1" && p != "luminaires_1" &&
            p != "echo_1" && p != "single") {
          Usage("unknown phase " + p);
        }
        f.phases.push_back(p);
      }
    } else if (a == "--ready-only")
      f.ready_only = true;
    else if (a == "--soak")
      f.soak = true;
    else if (a == "--requests")
      f.requests = std::atoi(value().c_str());
    else if (a == "--in-flight")
      f.in_flight = std::atoi(value().c_str());
    else if (a == "--quick") {
      f.patches = 2000;
      f.seconds = 2;
    } else if (a == "--help" || a == "-h")
      Usage("help");
    else
      Usage("unknown flag " + a);
  }
  if (f.server.empty() && !f.spawn) f.server = "127.0.0.1:50051";
  if (f.patches <= 0 || f.seconds <= 0 || f.streams <= 0 || f.requests < 0 || f.in_flight <= 0 ||
      f.in_flight > 32) {
    Usage("values must be positive (--in-flight at most 32, the server's per-stream limit)");
  }
  return f;
}

// The Cornell box with the walls and floor in their own (faint) groups.
client::SceneData CornellWithGroups() {
  StatusOr<client::SceneData> scene = cli::BuiltinCornellBox();
  if (!scene.ok()) {
    std::fprintf(stderr, "relight-load: %s\n", scene.status().ToString().c_str());
    std::exit(1);
  }
  for (v1::Surface& s : scene->surfaces) {
    if (s.name() == "red_wall" || s.name() == "green_wall" || s.name() == "floor") {
      s.mutable_emission()->set_r(0.2f);
      s.mutable_emission()->set_g(0.2f);
      s.mutable_emission()->set_b(0.2f);
      s.set_emitter_group(s.name() + "_glow");
    }
  }
  return std::move(scene).value();
}

// Eight isotropic luminaires 5 cm under the ceiling, two on each of four
// circuits: a layout whose circuit relights take the group fast path (the
// requests name circuits only, so each answer sums the 8 luminaire
// responses; the groups stay off).
// Returns the circuit names.
StatusOr<std::vector<std::string>> AddLuminaires(client::Client& c, const std::string& id) {
  v1::UpdateLayoutRequest req;
  req.set_scene_id(id);
  req.set_replace(true);
  std::vector<std::string> circuits;
  for (int k = 0; k < 8; ++k) {
    v1::Luminaire* l = req.add_luminaires();
    l->set_name("L" + std::to_string(k));
    l->set_circuit("circuit" + std::to_string(k / 2));
    if (k % 2 == 0) circuits.push_back(l->circuit());
    l->mutable_photometry()->set_isotropic_lm(20.0 + k);
    l->mutable_position_m()->set_x(0.1 + 0.12 * (k % 4));
    l->mutable_position_m()->set_y(0.5);
    l->mutable_position_m()->set_z(0.15 + 0.25 * (k / 4));
  }
  RELIGHT_RETURN_IF_ERROR(c.UpdateLayout(req).status());
  return circuits;
}

// The server's ETAs seen while a scene was being factored, and how far they
// were from the time that turned out to be left.
class EtaTimeline {
 public:
  void Add(const v1::SceneStatus& s, Clock::time_point t) {
    samples_.push_back({s.state(), s.eta_s(), t});
  }
  struct Error {
    int samples = 0;
    double min = 0, max = 0;  // (ETA - actual time left) / actual time left
  };
  // Over the samples of `state` after the first 10% of that stage's time
  // (the stage runs from its first sample to the first sample after it, or
  // to `ready`).
  Error StageError(v1::SceneState state, Clock::time_point ready) const {
    Error e;
    std::optional<Clock::time_point> begin, end;
    for (const Sample& s : samples_) {
      if (s.state == state && !begin) begin = s.t;
      if (begin && s.state != state && !end) end = s.t;
    }
    if (!begin) return e;
    if (!end) end = ready;
    const Clock::time_point from = *begin + (*end - *begin) / 10;
    for (const Sample& s : samples_) {
      if (s.state != state || s.t < from || s.eta_s < 0) continue;
      const double left = std::chrono::duration<double>(ready - s.t).count();
      if (left <= 0.05) continue;  // the last moments: any rounding is 100%
      const double err = (s.eta_s - left) / left;
      e.min = e.samples == 0 ? err : std::min(e.min, err);
      e.max = e.samples == 0 ? err : std::max(e.max, err);
      ++e.samples;
    }
    return e;
  }

 private:
  struct Sample {
    v1::SceneState state;
    double eta_s;
    Clock::time_point t;
  };
  std::vector<Sample> samples_;
};

// VmHWM of this process, MiB (0 if unreadable).
double PeakRssMib() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::atof(line.c_str() + 6) / 1024.0;
  }
  return 0;
}

struct Phase {
  uint64_t requests = 0, errors = 0;
  double seconds = 0;
  std::vector<double> latency_ms;
  double rate() const { return double(requests) / seconds; }
  double Percentile(double q) const {
    if (latency_ms.empty()) return 0;
    std::vector<double> v = latency_ms;
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, static_cast<std::size_t>(q * double(v.size())))];
  }
};

// `streams` threads, each with its own stream and one request in flight,
// for `seconds`.
Phase Run(client::Client& c, int streams, double seconds,
          const std::function<v1::RelightRequest(int, uint64_t)>& make) {
  Phase total;
  std::mutex mu;
  std::vector<std::thread> threads;
  const Clock::time_point t0 = Clock::now();
  const Clock::time_point end =
      t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  for (int t = 0; t < streams; ++t) {
    threads.emplace_back([&, t] {
      Phase local;
      auto stream = c.OpenRelightStream();
      for (uint64_t k = 0; Clock::now() < end; ++k) {
        const v1::RelightRequest req = make(t, k);
        const Clock::time_point s = Clock::now();
        v1::RelightResponse resp;
        if (!stream->Write(req) || !stream->Read(&resp)) {
          ++local.errors;
          break;
        }
        local.latency_ms.push_back(
            std::chrono::duration<double, std::milli>(Clock::now() - s).count());
        if (resp.error().code() != 0 || resp.request_id() != req.request_id()) ++local.errors;
        ++local.requests;
      }
      if (!stream->Close().ok()) ++local.errors;
      std::lock_guard<std::mutex> lock(mu);
      total.requests += local.requests;
      total.errors += local.errors;
      total.latency_ms.insert(total.latency_ms.end(), local.latency_ms.begin(),
                              local.latency_ms.end());
    });
  }
  for (auto& th : threads) th.join();
  total.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return total;
}

void Report(const char* name, const Phase& p, Json& j) {
  std::printf(
      "  %-10s %8.1f relights/s  p50 %7.2f ms  p99 %7.2f ms  (%llu requests, %llu errors)\n", name,
      p.rate(), p.Percentile(0.5), p.Percentile(0.99), static_cast<unsigned long long>(p.requests),
      static_cast<unsigned long long>(p.errors));
  Json& o = j.Set(name, Json());
  o.Set("relights_per_s", p.rate());
  o.Set("p50_ms", p.Percentile(0.5));
  o.Set("p99_ms", p.Percentile(0.99));
  o.Set("requests", static_cast<std::size_t>(p.requests));
  o.Set("errors", static_cast<std::size_t>(p.errors));
}

// ---------------------------------------------------------------- soak --
//
// The bounded load run (docs/benchmark.md, "soak"): N streams, each keeping
// W requests in flight (a writer and a reader thread per stream), cycling
// through dense, sparse, group and own-emission requests, M requests each
// (or for --seconds). Every response is checked: request id in order, no
// error, and the radiosity equal to the answer the same request got alone
// before the run (relative error <= 1e-4: batched solves may round
// differently), so load never buys wrong numbers. The server's RSS is
// sampled every 0.5 s; the run fails on any error or mismatch.

struct SoakResult {
  uint64_t requests = 0, errors = 0, mismatches = 0;
  double seconds = 0;
  std::vector<double> latency_ms;
  std::vector<double> rss_mb;  // one sample per 0.5 s
};

double MaxRelativeError(const std::vector<float>& got, const std::vector<float>& want) {
  if (got.size() != want.size()) return 1e30;
  double worst = 0, scale = 0;
  for (float w : want) scale = std::max(scale, double(std::abs(w)));
  for (std::size_t i = 0; i < got.size(); ++i)
    worst = std::max(worst, double(std::abs(got[i] - want[i])));
  return scale > 0 ? worst / scale : worst;
}

SoakResult Soak(client::Client& c, const Flags& f, const std::vector<v1::RelightRequest>& kinds,
                const std::vector<std::vector<float>>& expected) {
  SoakResult total;
  std::mutex mu;
  std::atomic<bool> done{false};
  const Clock::time_point t0 = Clock::now();
  const Clock::time_point end =
      t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(f.seconds));
  std::thread sampler([&] {
    while (!done.load()) {
      auto st = c.GetServerStats();
      if (st.ok()) {
        std::lock_guard<std::mutex> lock(mu);
        total.rss_mb.push_back(double(st->resident_memory_bytes()) / 1e6);
      }
      for (int i = 0; i < 50 && !done.load(); ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  std::vector<std::thread> streams;
  for (int t = 0; t < f.streams; ++t) {
    streams.emplace_back([&, t] {
      auto stream = c.OpenRelightStream();
      std::mutex smu;
      std::condition_variable cv;
      std::deque<std::pair<uint64_t, Clock::time_point>> sent;  // request id, send time
      bool writer_done = false;
      uint64_t local_errors = 0, local_mismatches = 0, answered = 0;
      std::vector<double> lat;
      std::thread writer([&] {
        for (uint64_t k = 0;; ++k) {
          if (f.requests > 0 ? k >= static_cast<uint64_t>(f.requests) : Clock::now() >= end) break;
          {
            std::unique_lock<std::mutex> lock(smu);
            cv.wait(lock, [&] { return sent.size() < static_cast<std::size_t>(f.in_flight); });
            sent.emplace_back(k, Clock::now());
            cv.notify_all();
          }
          v1::RelightRequest r = kinds[(k + static_cast<uint64_t>(t)) % kinds.size()];
          r.set_request_id(k);
          if (!stream->Write(r)) break;
        }
        std::lock_guard<std::mutex> lock(smu);
        writer_done = true;
        cv.notify_all();
      });
      for (;;) {
        {
          std::unique_lock<std::mutex> lock(smu);
          cv.wait(lock, [&] { return !sent.empty() || writer_done; });
          if (sent.empty()) break;
        }
        v1::RelightResponse resp;
        if (!stream->Read(&resp)) {
          ++local_errors;
          break;
        }
        std::pair<uint64_t, Clock::time_point> front;
        {
          std::lock_guard<std::mutex> lock(smu);
          front = sent.front();
          sent.pop_front();
          cv.notify_all();
        }
        lat.push_back(
            std::chrono::duration<double, std::milli>(Clock::now() - front.second).count());
        ++answered;
        if (resp.error().code() != 0 || resp.request_id() != front.first) {
          ++local_errors;
          continue;
        }
        const std::size_t kind = (front.first + static_cast<uint64_t>(t)) % kinds.size();
        if (MaxRelativeError(client::Radiosity(resp), expected[kind]) > 1e-4) ++local_mismatches;
      }
      writer.join();
      if (!stream->Close().ok()) ++local_errors;
      std::lock_guard<std::mutex> lock(mu);
      total.requests += answered;
      total.errors += local_errors;
      total.mismatches += local_mismatches;
      total.latency_ms.insert(total.latency_ms.end(), lat.begin(), lat.end());
    });
  }
  for (auto& th : streams) th.join();
  total.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  done = true;
  sampler.join();
  return total;
}

int RunSoak(client::Client& c, const Flags& f, const std::string& id, const v1::SceneStatus& ready,
            const std::vector<std::vector<float>>& emissions, Json& json) {
  const int n = static_cast<int>(ready.num_patches());
  // The request mix and, for each, its answer when sent alone.
  std::vector<v1::RelightRequest> kinds;
  for (int k = 0; k < 4; ++k) {
    v1::RelightRequest r;
    r.set_scene_id(id);
    r.set_encoding(k % 2 == 0 ? v1::FLOAT_LE_BYTES : v1::PACKED_FLOATS);
    const auto& e = emissions[static_cast<std::size_t>(k)];
    r.mutable_dense()->mutable_rgb()->Add(e.begin(), e.end());
    kinds.push_back(r);
  }
  for (int k = 0; k < 2; ++k) {
    v1::RelightRequest r;
    r.set_scene_id(id);
    for (int p = 0; p < 8; ++p) {
      r.mutable_sparse()->add_patches(static_cast<uint32_t>((p * 977 + k * 131) % n));
      for (int ch = 0; ch < 3; ++ch) r.mutable_sparse()->add_rgb(float(10 + p + ch + k));
    }
    kinds.push_back(r);
  }
  for (int k = 0; k < 3; ++k) {
    v1::RelightRequest r;
    r.set_scene_id(id);
    for (const std::string& g : ready.emitter_groups()) {
      v1::Rgb s;
      s.set_r(float(k + 1) / 3);
      s.set_g(float(g.size() % 4) / 4);
      s.set_b(0.5f);
      (*r.mutable_groups()->mutable_scales())[g] = s;
    }
    kinds.push_back(r);
  }
  v1::RelightRequest own;
  own.set_scene_id(id);
  own.mutable_own();
  kinds.push_back(own);
  std::vector<std::vector<float>> expected;
  for (const v1::RelightRequest& r : kinds) {
    auto resp = c.Solve(r);
    if (!resp.ok()) {
      std::fprintf(stderr, "relight-load: reference solve: %s\n", resp.status().ToString().c_str());
      return 1;
    }
    expected.push_back(client::Radiosity(*resp));
  }
  std::printf(
      "soak: %d streams x %s, %d in flight each, %zu request kinds (dense, sparse, groups, own)\n",
      f.streams,
      f.requests > 0 ? (std::to_string(f.requests) + " requests").c_str()
                     : (std::to_string(f.seconds) + " s").c_str(),
      f.in_flight, kinds.size());
  const SoakResult r = Soak(c, f, kinds, expected);
  Phase p;
  p.requests = r.requests;
  p.errors = r.errors;
  p.seconds = r.seconds;
  p.latency_ms = r.latency_ms;
  // Memory: the first sample after a tenth of the run (warm: every buffer
  // and cache allocated) against the last and the largest.
  const std::size_t warm =
      r.rss_mb.empty() ? 0 : std::min(r.rss_mb.size() - 1, r.rss_mb.size() / 10);
  const double rss_warm = r.rss_mb.empty() ? 0 : r.rss_mb[warm];
  const double rss_last = r.rss_mb.empty() ? 0 : r.rss_mb.back();
  const double rss_max = r.rss_mb.empty() ? 0 : *std::max_element(r.rss_mb.begin(), r.rss_mb.end());
  std::printf("  %.1f s: %llu requests, %.1f relights/s, p50 %.2f ms, p99 %.2f ms, max %.2f ms\n",
              r.seconds, static_cast<unsigned long long>(r.requests), p.rate(), p.Percentile(0.5),
              p.Percentile(0.99), p.Percentile(1.0));
  std::printf(
      "  errors %llu, wrong answers %llu; server RSS warm %.0f MB, last %.0f MB, max %.0f MB (%zu "
      "samples)\n",
      static_cast<unsigned long long>(r.errors), static_cast<unsigned long long>(r.mismatches),
      rss_warm, rss_last, rss_max, r.rss_mb.size());
  Json& o = json.Set("soak", Json());
  o.Set("streams", f.streams);
  o.Set("requests_per_stream", f.requests);
  o.Set("in_flight", f.in_flight);
  o.Set("seconds", r.seconds);
  o.Set("requests", static_cast<std::size_t>(r.requests));
  o.Set("relights_per_s", p.rate());
  o.Set("p50_ms", p.Percentile(0.5));
  o.Set("p99_ms", p.Percentile(0.99));
  o.Set("errors", static_cast<std::size_t>(r.errors));
  o.Set("wrong_answers", static_cast<std::size_t>(r.mismatches));
  o.Set("rss_warm_mb", rss_warm);
  o.Set("rss_last_mb", rss_last);
  o.Set("rss_max_mb", rss_max);
  Json& samples = o.Set("rss_mb_every_0_5_s", Json::Array());
  for (double v : r.rss_mb) samples.Push(Json(v));
  // Stable memory: the last sample within 5% (or 16 MB) of the warm one.
  const bool stable = rss_last <= std::max(rss_warm * 1.05, rss_warm + 16);
  if (!stable) std::printf("  memory grew during the run\n");
  return r.errors == 0 && r.mismatches == 0 && stable ? 0 : 1;
}

int Main(int argc, char** argv) {
  const Flags flags = ParseFlags(argc, argv);
  std::string token;
  if (!flags.token_file.empty()) {
    std::ifstream in(flags.token_file);
    std::getline(in, token);
  }
  std::unique_ptr<service::RelightServer> spawned;
  std::filesystem::path tmp;
  std::string address = flags.server;
  if (flags.spawn) {
    char tmpl[] = "/tmp/relight-load-XXXXXX";
    tmp = mkdtemp(tmpl);
    service::ServerOptions o;
    o.listen_address = "127.0.0.1:0";
    o.db_path = (tmp / "relight.db").string();
    o.token = token;
    if (flags.batch_window_us >= 0)
      o.batching.window = std::chrono::microseconds(flags.batch_window_us);
    SetLogEnabled(false);
    auto s = service::RelightServer::Create(o);
    if (!s.ok()) {
      std::fprintf(stderr, "relight-load: %s\n", s.status().ToString().c_str());
      return 1;
    }
    spawned = std::move(*s);
    address = "127.0.0.1:" + std::to_string(spawned->port());
  }
  client::ConnectOptions co;
  co.address = address;
  co.token = token;
  auto c = client::Client::Connect(co);

  const client::SceneData scene = CornellWithGroups();
  client::UploadOptions uo;
  uo.name = "cornell-box";
  uo.meshing.set_target_patches(static_cast<uint32_t>(flags.patches));
  const Clock::time_point t_up = Clock::now();
  auto up = c->Upload(scene, uo);
  if (!up.ok()) {
    std::fprintf(stderr, "relight-load: upload: %s\n", up.status().ToString().c_str());
    return 1;
  }
  std::fprintf(stderr, "uploaded %s: %u patches, %s\n", up->scene_id().c_str(), up->num_patches(),
               up->cache_hit() ? "cache hit" : "factorizing");
  EtaTimeline timeline;
  const bool trace = std::getenv("RELIGHT_LOAD_TRACE") != nullptr;
  auto ready = c->WaitReady(up->scene_id(), [&](const v1::SceneStatus& s) {
    timeline.Add(s, Clock::now());
    if (trace) {
      std::fprintf(stderr, "\ntrace %.3f %s %.4f %.3f",
                   std::chrono::duration<double>(Clock::now() - t_up).count(),
                   v1::SceneState_Name(s.state()).c_str(), s.progress(), s.eta_s());
    }
    std::fprintf(stderr, "\r  %-12s %5.1f%%  ETA %5.0f s   ",
                 v1::SceneState_Name(s.state()).c_str(), 100 * s.progress(), s.eta_s());
  });
  std::fprintf(stderr, "\n");
  if (!ready.ok()) {
    std::fprintf(stderr, "relight-load: %s\n", ready.status().ToString().c_str());
    return 1;
  }
  const Clock::time_point t_ready = Clock::now();
  const double ready_s = std::chrono::duration<double>(t_ready - t_up).count();
  const int n = static_cast<int>(ready->num_patches());
  const std::string id = up->scene_id();
  std::printf(
      "Cornell box, %d patches, READY in %.1f s (form factors %.1f s, factoring %.1f s), %d "
      "groups\n",
      n, ready_s, ready->timings().form_factors_s(), ready->timings().factoring_s(),
      ready->emitter_groups_size());
  Json pipeline;
  pipeline.Set("patches", n);
  pipeline.Set("ready_s", ready_s);
  pipeline.Set("form_factors_s", ready->timings().form_factors_s());
  pipeline.Set("factoring_s", ready->timings().factoring_s());
  if (!up->cache_hit()) {
    for (const auto& [state, name] :
         {std::pair{v1::FORM_FACTORS, "form_factors"}, std::pair{v1::FACTORING, "factoring"}}) {
      const EtaTimeline::Error e = timeline.StageError(state, t_ready);
      if (e.samples == 0) continue;
      std::printf(
          "  ETA during %s (after its first 10%%, %d samples): %+.0f%% to %+.0f%% of the "
          "time left\n",
          name, e.samples, 100 * e.min, 100 * e.max);
      pipeline.Set(std::string(name) + "_eta_error_min", e.min);
      pipeline.Set(std::string(name) + "_eta_error_max", e.max);
    }
  }
  if (flags.spawn) {
    const double rss = PeakRssMib();
    std::printf("  peak RSS of this process (server and client): %.0f MiB\n", rss);
    pipeline.Set("peak_rss_mib", rss);
  }
  if (flags.ready_only) {
    Json json;
    json.Set("version", 1);
    json.Set("pipeline", std::move(pipeline));
    if (!flags.json_path.empty()) std::ofstream(flags.json_path) << json.Dump() << "\n";
    c.reset();
    spawned.reset();
    if (!tmp.empty()) std::filesystem::remove_all(tmp);
    return 0;
  }

  std::mt19937 rng(1);
  std::vector<std::vector<float>> emissions(16);
  for (auto& e : emissions) {
    e.assign(3 * static_cast<std::size_t>(n), 0.0f);
    for (int k = 0; k < 20; ++k) {
      const std::size_t p = rng() % static_cast<std::size_t>(n);
      for (int ch = 0; ch < 3; ++ch) e[3 * p + ch] = float(rng() % 100);
    }
  }
  auto dense = [&](int t, uint64_t k) {
    v1::RelightRequest r;
    r.set_scene_id(id);
    r.set_request_id(k);
    r.set_encoding(v1::FLOAT_LE_BYTES);
    const auto& e = emissions[(static_cast<std::size_t>(t) * 7 + k) % emissions.size()];
    r.mutable_dense()->mutable_rgb()->Add(e.begin(), e.end());
    return r;
  };
  auto groups = [&](int, uint64_t k) {
    v1::RelightRequest r;
    r.set_scene_id(id);
    r.set_request_id(k);
    r.set_encoding(v1::FLOAT_LE_BYTES);
    for (const std::string& g : ready->emitter_groups()) {
      v1::Rgb s;
      const float v = float((k + g.size()) % 10) / 10.0f;
      s.set_r(v);
      s.set_g(v);
      s.set_b(v);
      (*r.mutable_groups()->mutable_scales())[g] = s;
    }
    return r;
  };

  Json json;
  json.Set("version", 1);
  if (flags.soak) {
    const int rc = RunSoak(*c, flags, id, *ready, emissions, json);
    if (!flags.json_path.empty()) std::ofstream(flags.json_path) << json.Dump() << "\n";
    c.reset();
    spawned.reset();
    if (!tmp.empty()) std::filesystem::remove_all(tmp);
    return rc;
  }
  json.Set("pipeline", std::move(pipeline));
  Json& serving = json.Set("serving", Json());
  serving.Set("patches", n);
  serving.Set("streams", flags.streams);
  serving.Set("seconds_per_phase", flags.seconds);
  serving.Set("ready_s", ready_s);
  uint64_t errors = 0;
  Phase d1, dk;
  if (flags.Runs("dense_1")) {
    d1 = Run(*c, 1, flags.seconds, dense);
    Report("dense_1", d1, serving);
    errors += d1.errors;
  }
  if (flags.Runs("dense_k")) {
    dk = Run(*c, flags.streams, flags.seconds, dense);
    Report("dense_k", dk, serving);
    errors += dk.errors;
  }
  if (flags.Runs("dense_1") && flags.Runs("dense_k")) {
    std::printf("  %d streams / 1 stream throughput: %.2fx\n", flags.streams,
                dk.rate() / d1.rate());
    serving.Set("dense_k_over_1", dk.rate() / d1.rate());
  }
  if (flags.Runs("groups_1")) {
    const Phase g1 = Run(*c, 1, flags.seconds, groups);
    Report("groups_1", g1, serving);
    errors += g1.errors;
  }
  if (flags.Runs("luminaires_1")) {
    StatusOr<std::vector<std::string>> circuits = AddLuminaires(*c, id);
    if (!circuits.ok()) {
      std::fprintf(stderr, "relight-load: layout: %s\n", circuits.status().ToString().c_str());
      return 1;
    }
    auto levels = [&](int, uint64_t k) {
      v1::RelightRequest r;
      r.set_scene_id(id);
      r.set_request_id(k);
      r.set_encoding(v1::FLOAT_LE_BYTES);
      for (std::size_t i = 0; i < circuits->size(); ++i) {
        v1::Rgb s;
        const float v = float((k + i) % 10) / 10.0f;
        s.set_r(v);
        s.set_g(v);
        s.set_b(v);
        (*r.mutable_groups()->mutable_scales())[(*circuits)[i]] = s;
      }
      return r;
    };
    const Phase l1 = Run(*c, 1, flags.seconds, levels);
    Report("luminaires_1", l1, serving);
    errors += l1.errors;
  }
  if (flags.Runs("echo_1")) {
    // gRPC alone, messages of a group request's and its response's sizes.
    const v1::RelightRequest req = groups(0, 1);
    v1::RelightResponse resp;
    resp.set_radiosity_le(std::string(3 * sizeof(float) * static_cast<std::size_t>(n), '\0'));
    resp.set_num_patches(static_cast<uint32_t>(n));
    resp.set_request_id(1);
    resp.set_server_ms(0.1);
    resp.set_path(v1::GROUP_RESPONSES);
    resp.set_batch_size(1);
    const EchoResult e = RunGrpcEcho(req.ByteSizeLong(), resp.ByteSizeLong(), flags.seconds);
    Phase p;
    p.requests = e.requests;
    p.errors = e.errors;
    p.seconds = e.seconds;
    p.latency_ms = e.latency_ms;
    Report("echo_1", p, serving);
    errors += p.errors;
  }
  if (!flags.Runs("single")) {
    if (!flags.json_path.empty()) std::ofstream(flags.json_path) << json.Dump() << "\n";
    c.reset();
    spawned.reset();
    if (!tmp.empty()) std::filesystem::remove_all(tmp);
    return errors == 0 ? 0 : 1;
  }

  // Single request end to end vs engine solve + payload transfer, same run.
  // Transfer: a group request moves the same response bytes with no solve;
  // a dense request rejected by the server for a NaN in its last value moves
  // the same request bytes, fully parsed and validated, with no solve.
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  std::vector<double> e2e, server_ms, up_bytes, down_bytes, engine_ms;
  for (int k = 0; k < 15; ++k) {
    v1::RelightRequest r = dense(0, static_cast<uint64_t>(k));
    Clock::time_point s = Clock::now();
    auto resp = c->Solve(r);
    e2e.push_back(std::chrono::duration<double, std::milli>(Clock::now() - s).count());
    if (resp.ok()) server_ms.push_back(resp->server_ms());
    v1::RelightRequest bad = r;
    bad.mutable_dense()->set_rgb(3 * n - 1, NAN);
    s = Clock::now();
    (void)c->Solve(bad);
    up_bytes.push_back(std::chrono::duration<double, std::milli>(Clock::now() - s).count());
    s = Clock::now();
    (void)c->Solve(groups(0, static_cast<uint64_t>(k)));
    down_bytes.push_back(std::chrono::duration<double, std::milli>(Clock::now() - s).count());
  }
  if (spawned) {  // the engine's own time for the same solve
    auto scene_ptr = spawned->manager()->Acquire(id);
    if (scene_ptr.ok()) {
      const auto& e = emissions[0];
      std::vector<float> b(e.size());
      for (int k = 0; k < 15; ++k) {
        const Clock::time_point s = Clock::now();
        (void)(*scene_ptr)->system->Solve(e, b);
        engine_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - s).count());
      }
    }
  }
  const double e2e_ms = median(e2e), transfer_ms = median(up_bytes) + median(down_bytes);
  serving.Set("single_e2e_ms", e2e_ms);
  serving.Set("payload_transfer_ms", transfer_ms);
  std::printf("  single dense relight end to end %.2f ms; payload transfer %.2f ms", e2e_ms,
              transfer_ms);
  if (!engine_ms.empty()) {
    const double eng = median(engine_ms);
    serving.Set("engine_solve_ms", eng);
    serving.Set("single_over_engine_plus_transfer", e2e_ms / (eng + transfer_ms));
    std::printf("; engine solve %.2f ms => %.2fx of (engine + transfer)", eng,
                e2e_ms / (eng + transfer_ms));
    if (!server_ms.empty()) {
      // The server's own share: receive to send, less the engine's solve.
      const double srv = median(server_ms);
      serving.Set("single_server_ms", srv);
      serving.Set("single_server_over_engine_ms", srv - eng);
      std::printf("\n  server receive-to-send %.2f ms, %.2f ms above the engine solve", srv,
                  srv - eng);
    }
  }
  std::printf("\n");
  auto stats = c->GetServerStats();
  if (stats.ok()) {
    serving.Set("mean_batch_size", stats->mean_batch_size());
    serving.Set("max_batch_size", static_cast<int>(stats->max_batch_size()));
    serving.Set("resident_memory_mb", double(stats->resident_memory_bytes()) / 1e6);
    std::printf("  server: mean batch %.2f, max batch %u, %llu errors, RSS %.0f MB\n",
                stats->mean_batch_size(), stats->max_batch_size(),
                static_cast<unsigned long long>(stats->relight_errors()),
                double(stats->resident_memory_bytes()) / 1e6);
  }
  if (!flags.json_path.empty()) {
    std::ofstream out(flags.json_path);
    out << json.Dump() << "\n";
  }
  c.reset();
  spawned.reset();
  if (!tmp.empty()) std::filesystem::remove_all(tmp);
  return errors == 0 ? 0 : 1;
}

}  // namespace
}  // namespace relight::bench

int main(int argc, char** argv) { return relight::bench::Main(argc, argv); }
