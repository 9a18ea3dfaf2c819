#include "tests/bench/contact_section.h"

#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <span>
#include <string>
#include <vector>

#include "server/engine/form_factors.h"
#include "server/engine/mesher.h"
#include "server/engine/scene_file.h"
#include "tests/bench/solver_figures.h"

namespace relight::bench {
namespace {

template <typename T>
T OrDie(StatusOr<T> v, const char* stage) {
  if (!v.ok()) {
    std::fprintf(stderr, "relight-bench: contact: %s: %s\n", stage, v.status().ToString().c_str());
    std::exit(1);
  }
  return std::move(v).value();
}

struct Run {
  std::string label;
  engine::Mesh mesh;
  std::vector<double> b;  // n x 3 radiosity
  double mesh_s = 0, form_factor_s = 0, form_factor_cpu_s = 0, solve_s = 0;
  int iterations = 0;
  engine::FormFactorStats stats;
};

// CPU time of the whole process (all threads), s: on a shared machine a
// steadier measure of the form factors' work than wall time.
double ProcessCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

// B = E + rho / A * G B by Jacobi iteration on the packed lower triangle of
// G as computed (no row rescale: the few rows above 1 are at most 0.14 %
// over), the same for every mesh, to a relative change below 1e-7: no
// factorization, so the fine mesh runs in seconds.
int SolveJacobi(const engine::Scene& scene, const engine::Mesh& mesh,
                const engine::SymmetricCoupling& g, std::vector<double>& b) {
  const std::size_t n = mesh.patches.size();
  std::vector<double> e(3 * n), scale(3 * n), y(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    const engine::Patch& p = mesh.patches[i];
    const engine::Surface& s = scene.surfaces[static_cast<std::size_t>(p.surface)];
    for (std::size_t c = 0; c < 3; ++c) {
      e[3 * i + c] = s.emission_w_m2[c];
      scale[3 * i + c] = s.reflectance[c] / p.area_m2;
    }
  }
  b = e;
  int it = 0;
  for (; it < 500; ++it) {
    std::fill(y.begin(), y.end(), 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      const std::span<const float> row = g.row(static_cast<int>(i));
      double s0 = 0, s1 = 0, s2 = 0;
      const double b0 = b[3 * i], b1 = b[3 * i + 1], b2 = b[3 * i + 2];
      for (std::size_t j = 0; j < i; ++j) {
        const double gij = row[j];
        s0 += gij * b[3 * j];
        s1 += gij * b[3 * j + 1];
        s2 += gij * b[3 * j + 2];
        y[3 * j] += gij * b0;
        y[3 * j + 1] += gij * b1;
        y[3 * j + 2] += gij * b2;
      }
      y[3 * i] += s0;
      y[3 * i + 1] += s1;
      y[3 * i + 2] += s2;
    }
    double change = 0, size = 0;
    for (std::size_t k = 0; k < 3 * n; ++k) {
      const double next = e[k] + scale[k] * y[k];
      change = std::max(change, std::abs(next - b[k]));
      size = std::max(size, std::abs(next));
      b[k] = next;
    }
    if (change <= 1e-7 * size) break;
  }
  return it + 1;
}

Run Relight(const engine::Scene& scene, int target, bool graded, const char* label) {
  Run r;
  r.label = label;
  auto t0 = Clock::now();
  r.mesh = OrDie(engine::MeshScene(scene, {.target_patches = target, .grade_contacts = graded},
                                   {.max_patches = 1'000'000}),
                 "mesh");
  r.mesh_s = Seconds(t0);
  t0 = Clock::now();
  const double cpu0 = ProcessCpuSeconds();
  const engine::SymmetricCoupling g =
      OrDie(engine::ComputeCoupling(scene, r.mesh, {}, {}, &r.stats), "form factors");
  r.form_factor_s = Seconds(t0);
  r.form_factor_cpu_s = ProcessCpuSeconds() - cpu0;
  t0 = Clock::now();
  r.iterations = SolveJacobi(scene, r.mesh, g, r.b);
  r.solve_s = Seconds(t0);
  std::printf(
      "  %-22s %6d patches: mesh %.3f s, form factors %.2f s (CPU %.2f s; %lld pairs traced, %lld "
      "rays),"
      " Jacobi %d iterations %.2f s\n",
      label, r.mesh.num_patches(), r.mesh_s, r.form_factor_s, r.form_factor_cpu_s,
      static_cast<long long>(r.stats.pairs_traced), static_cast<long long>(r.stats.rays),
      r.iterations, r.solve_s);
  return r;
}

// The first floor patch containing p (floor faces up, +y), or -1.
int FloorPatchAt(const engine::Mesh& mesh, int floor_surface, Vec3 p) {
  for (int i = 0; i < mesh.num_patches(); ++i) {
    const engine::Patch& q = mesh.patches[static_cast<std::size_t>(i)];
    if (q.surface != floor_surface) continue;
    bool inside = true;
    for (int k = 0; k < q.num_corners && inside; ++k) {
      const Vec3 a = q.corners_m[static_cast<std::size_t>(k)];
      const Vec3 c = q.corners_m[static_cast<std::size_t>((k + 1) % q.num_corners)];
      inside = Dot(Cross(c - a, p - a), q.normal) >= 0;
    }
    if (inside) return i;
  }
  return -1;
}

double Luminance(const Run& r, int patch) {
  const std::size_t i = 3 * static_cast<std::size_t>(patch);
  return 0.2126 * r.b[i] + 0.7152 * r.b[i + 1] + 0.0722 * r.b[i + 2];
}

struct Sample {
  std::string block;
  Vec3 p;
};

// Points 10 mm outside each footprint edge of both blocks, at a quarter,
// half and three quarters of the edge.
std::vector<Sample> SamplePoints(const engine::Scene& scene) {
  std::vector<Sample> out;
  for (const char* name : {"short_block", "tall_block"}) {
    int32_t s = -1;
    for (std::size_t k = 0; k < scene.surfaces.size(); ++k) {
      if (scene.surfaces[k].name == name) s = static_cast<int32_t>(k);
    }
    std::vector<Vec3> foot;
    for (const engine::Face& f : scene.faces) {
      if (f.surface != s) continue;
      for (int k = 0; k < f.num_vertices; ++k) {
        const Vec3 v =
            scene.vertices_m[static_cast<std::size_t>(f.vertex[static_cast<std::size_t>(k)])];
        if (v.y == 0 && std::find(foot.begin(), foot.end(), v) == foot.end()) foot.push_back(v);
      }
    }
    Vec3 centre;
    for (const Vec3& v : foot) centre += (1.0 / double(foot.size())) * v;
    std::sort(foot.begin(), foot.end(), [&](Vec3 a, Vec3 b) {
      return std::atan2(a.z - centre.z, a.x - centre.x) <
             std::atan2(b.z - centre.z, b.x - centre.x);
    });
    for (std::size_t k = 0; k < foot.size(); ++k) {
      const Vec3 a = foot[k], b = foot[(k + 1) % foot.size()];
      const Vec3 mid = 0.5 * (a + b);
      Vec3 out_dir = Normalize(Vec3{b.z - a.z, 0, a.x - b.x});
      if (Dot(out_dir, mid - centre) < 0) out_dir = -1.0 * out_dir;
      for (double t : {0.25, 0.5, 0.75}) out.push_back({name, a + t * (b - a) + 0.010 * out_dir});
    }
  }
  return out;
}

}  // namespace

void RunContactSection(int patches, int fine_patches, Json& root) {
  const engine::Scene scene = OrDie(engine::LoadCornellBox(), "load");
  int floor_surface = -1;
  for (std::size_t k = 0; k < scene.surfaces.size(); ++k) {
    if (scene.surfaces[k].name == "floor") floor_surface = static_cast<int>(k);
  }
  std::printf("Contact grading, Cornell box: floor radiosity 10 mm from the blocks' feet\n");
  const std::vector<Run> runs = {
      Relight(scene, patches, false, "uniform"),
      Relight(scene, patches, true, "graded"),
      Relight(scene, fine_patches, false, "fine_uniform"),
      Relight(scene, fine_patches, true, "fine_graded"),
  };
  const std::vector<Sample> samples = SamplePoints(scene);
  Json& j = root.Set("contact", Json());
  Json& jr = j.Set("runs", Json::Array());
  for (const Run& r : runs) {
    Json& x = jr.Push(Json());
    x.Set("label", r.label);
    x.Set("patches", r.mesh.num_patches());
    x.Set("mesh_s", r.mesh_s);
    x.Set("form_factor_s", r.form_factor_s);
    x.Set("form_factor_cpu_s", r.form_factor_cpu_s);
    x.Set("pairs_traced", r.stats.pairs_traced);
    x.Set("rays", r.stats.rays);
    x.Set("jacobi_iterations", r.iterations);
    x.Set("jacobi_s", r.solve_s);
  }
  std::printf(
      "  %-11s %7s %7s  %9s %9s %9s %9s  (Y of the floor patch holding the point;"
      " its sqrt(area), mm)\n",
      "block", "x", "z", "uniform", "graded", "fine_u", "fine_g");
  Json& jp = j.Set("points", Json::Array());
  // err[r][k]: run r (0 uniform, 1 graded) against reference k (0 fine
  // uniform, 1 fine graded): sum, sum of |.|, max |.|, points closer.
  double sum[2][2] = {}, abs_sum[2][2] = {}, worst[2][2] = {};
  int closer[2] = {}, count = 0;
  for (const Sample& s : samples) {
    double y[4] = {}, edge_mm[4] = {};
    bool ok = true;
    for (std::size_t k = 0; k < runs.size() && ok; ++k) {
      const int i = FloorPatchAt(runs[k].mesh, floor_surface, s.p);
      ok = i >= 0;
      if (!ok) break;
      y[k] = Luminance(runs[k], i);
      edge_mm[k] = 1e3 * std::sqrt(runs[k].mesh.patches[static_cast<std::size_t>(i)].area_m2);
    }
    if (!ok) continue;
    std::printf("  %-11s %7.4f %7.4f  %9.4f %9.4f %9.4f %9.4f  (%4.1f %4.1f %4.1f %4.1f)\n",
                s.block.c_str(), s.p.x, s.p.z, y[0], y[1], y[2], y[3], edge_mm[0], edge_mm[1],
                edge_mm[2], edge_mm[3]);
    Json& x = jp.Push(Json());
    x.Set("block", s.block);
    x.Set("x_m", s.p.x);
    x.Set("z_m", s.p.z);
    for (std::size_t k = 0; k < runs.size(); ++k) {
      x.Set(runs[k].label, y[k]);
      x.Set(runs[k].label + "_edge_mm", edge_mm[k]);
    }
    for (int r = 0; r < 2; ++r) {
      for (int k = 0; k < 2; ++k) {
        const double e = y[r] / y[2 + k] - 1;
        sum[r][k] += e;
        abs_sum[r][k] += std::abs(e);
        worst[r][k] = std::max(worst[r][k], std::abs(e));
      }
    }
    for (int k = 0; k < 2; ++k) {
      closer[k] += std::abs(y[1] - y[2 + k]) < std::abs(y[0] - y[2 + k]);
    }
    ++count;
  }
  const double nn = std::max(count, 1);
  j.Set("points_compared", count);
  const char* refs[2] = {"fine_uniform", "fine_graded"};
  const char* names[2] = {"uniform", "graded"};
  for (int k = 0; k < 2; ++k) {
    Json& jk = j.Set(std::string("against_") + refs[k], Json());
    std::printf("  against %s, %d points:", refs[k], count);
    for (int r = 0; r < 2; ++r) {
      Json& jrk = jk.Set(names[r], Json());
      jrk.Set("mean_error", sum[r][k] / nn);
      jrk.Set("mean_abs_error", abs_sum[r][k] / nn);
      jrk.Set("max_abs_error", worst[r][k]);
      std::printf(" %s mean %+.1f %% (mean |err| %.1f %%, max %.1f %%);", names[r],
                  100 * sum[r][k] / nn, 100 * abs_sum[r][k] / nn, 100 * worst[r][k]);
    }
    jk.Set("graded_closer", closer[k]);
    std::printf(" graded closer at %d\n", closer[k]);
  }
  std::printf("\n");
}

}  // namespace relight::bench
