#include "tests/bench/cornell_section.h"

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#include "server/engine/content_hash.h"
#include "server/engine/form_factors.h"
#include "server/engine/mesher.h"
#include "server/engine/radiosity_system.h"
#include "server/engine/scene_file.h"

namespace relight::bench {
namespace {

// VmHWM / VmRSS of this process, MiB, from /proc/self/status.
double ProcStatusMb(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key, 0) == 0) return std::atof(line.c_str() + std::string(key).size()) / 1024.0;
  }
  return 0;
}

// Resets the peak-RSS mark (Linux: "5" > /proc/self/clear_refs), so the peak
// seen afterwards belongs to the stage that follows, not to the machine
// section's 512 MB bandwidth buffer.
bool ResetPeakRss() {
  std::ofstream out("/proc/self/clear_refs");
  out << "5";
  return static_cast<bool>(out);
}

template <typename T>
T OrDie(StatusOr<T> v, const char* stage) {
  if (!v.ok()) {
    std::fprintf(stderr, "relight-bench: cornell: %s: %s\n", stage, v.status().ToString().c_str());
    std::exit(1);
  }
  return std::move(v).value();
}

void RunOne(int target, bool grade_contacts, int repeats, const Machine& machine, Json& list) {
  using engine::Scalar;
  auto t0 = Clock::now();
  const engine::Scene scene = OrDie(engine::LoadCornellBox(), "load");
  const engine::MeshOptions mesh_options{.target_patches = target,
                                         .grade_contacts = grade_contacts};
  const engine::Mesh mesh = OrDie(engine::MeshScene(scene, mesh_options), "mesh");
  const double mesh_s = Seconds(t0);
  const int n = mesh.num_patches();

  const bool peak_reset = ResetPeakRss();
  const double rss_before_mb = ProcStatusMb("VmRSS:");
  const engine::FormFactorOptions ff_options;  // default quality
  engine::FormFactorStats stats;
  t0 = Clock::now();
  engine::SymmetricCoupling g =
      OrDie(engine::ComputeCoupling(scene, mesh, ff_options, {}, &stats), "form factors");
  const double ff_s = Seconds(t0);
  const double ff_peak_mb = ProcStatusMb("VmHWM:");

  std::vector<double> area(static_cast<std::size_t>(n));
  std::vector<engine::Rgb> rho(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const engine::Patch& p = mesh.patches[static_cast<std::size_t>(i)];
    area[static_cast<std::size_t>(i)] = p.area_m2;
    rho[static_cast<std::size_t>(i)] =
        scene.surfaces[static_cast<std::size_t>(p.surface)].reflectance;
  }
  const engine::RadiosityInput input{area, rho, &g};
  t0 = Clock::now();
  {
    // Assembly and factorization of all channels, as the service runs them.
    const engine::RadiositySystem sys = OrDie(engine::RadiositySystem::Build(input), "build");
    (void)sys;
  }
  const double build_s = Seconds(t0);
  const double pipeline_s = mesh_s + ff_s + build_s;
  const double g_mb = double(g.size_bytes()) / (1024.0 * 1024.0);

  Json& j = list.Push(Json());
  j.Set("target_patches", target);
  j.Set("patches", n);
  j.Set("grade_contacts", grade_contacts);
  j.Set("content_hash", engine::ContentHash(scene, mesh_options, ff_options));
  j.Set("form_factor_options", ff_options.ToString());
  j.Set("mesh_s", mesh_s);
  j.Set("form_factor_s", ff_s);
  j.Set("pipeline_build_s", build_s);
  j.Set("pipeline_s", pipeline_s);
  j.Set("pairs", stats.pairs);
  j.Set("pairs_facing", stats.pairs_facing);
  j.Set("pairs_traced", stats.pairs_traced);
  j.Set("pairs_refined", stats.pairs_refined);
  j.Set("rays", stats.rays);
  j.Set("pairs_per_s", double(stats.pairs) / ff_s);
  j.Set("rays_per_s", double(stats.rays) / ff_s);
  j.Set("g_mb", g_mb);
  j.Set("rss_before_form_factors_mb", rss_before_mb);
  j.Set("form_factor_peak_rss_mb", peak_reset ? ff_peak_mb : -1.0);
  j.Set("form_factor_peak_over_g", peak_reset ? ff_peak_mb / g_mb : -1.0);

  std::printf("Cornell box, %d patches (target %d, contact grading %s): mesh %.3f s\n", n, target,
              grade_contacts ? "on" : "off", mesh_s);
  std::printf("  form factors   %8.2f s  %.3g pairs/s (%lld facing, %lld traced), %.3g rays/s\n",
              ff_s, double(stats.pairs) / ff_s, static_cast<long long>(stats.pairs_facing),
              static_cast<long long>(stats.pairs_traced), double(stats.rays) / ff_s);
  std::printf("  assembly + factorization of all channels %.2f s; pipeline %.2f s\n", build_s,
              pipeline_s);
  std::printf("  peak RSS during form factors %.1f MiB = %.3fx G (%.1f MiB; %.1f MiB before)\n",
              ff_peak_mb, ff_peak_mb / g_mb, g_mb, rss_before_mb);

  const Status s = MeasureSolver(input, Scalar::kFloat, repeats, machine,
                                 "Cornell box, " + std::to_string(n) + " patches", j);
  if (!s.ok()) {
    std::fprintf(stderr, "relight-bench: cornell: solver: %s\n", s.ToString().c_str());
    std::exit(1);
  }
  j.Set("peak_rss_mb", ProcStatusMb("VmHWM:"));
}

}  // namespace

void RunCornellSection(const std::vector<int>& patch_counts, bool grade_contacts, int repeats,
                       const Machine& machine, Json& root) {
  Json& list = root.Set("cornell", Json::Array());
  for (int target : patch_counts) RunOne(target, grade_contacts, repeats, machine, list);
}

}  // namespace relight::bench
