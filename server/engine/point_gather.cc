#include "server/engine/point_gather.h"

#include <immintrin.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <new>
#include <thread>

#include "server/common/check.h"
#include "server/common/cpu.h"
#include "server/engine/blas.h"
#include "server/engine/form_factors.h"
#include "server/engine/jitter.h"
#include "server/engine/parallel.h"

namespace relight::engine {
namespace {

// Rays per rtcOccluded1M call, as in form_factors.cc.
constexpr std::size_t kFlushRays = 1024;
// Points per ParallelFor chunk: a point against 10^4 patches is about a
// millisecond, so cancel and progress stay prompt.
constexpr int kGrain = 4;

struct PatchGeom {
  std::array<Vec3, 4> c;
  int m = 4;
  Vec3 n;
  double d = 0;  // plane offset n . x
  Vec3 centroid;
  double diameter = 0;
};

Vec3 Bilinear(const PatchGeom& p, double u, double v) {
  return ((1 - u) * (1 - v)) * p.c[0] + (u * (1 - v)) * p.c[1] + (u * v) * p.c[2] +
         ((1 - u) * v) * p.c[3];
}

// The vertex mean of p clipped to n . (y - x) >= 0. REQUIRES: some corner
// strictly above the plane.
Vec3 ClippedCentre(Vec3 x, Vec3 n, const PatchGeom& p) {
  Vec3 sum;
  int k = 0;
  for (int a = 0; a < p.m; ++a) {
    const Vec3 pa = p.c[static_cast<std::size_t>(a)],
               pb = p.c[static_cast<std::size_t>((a + 1) % p.m)];
    const double ha = Dot(n, pa - x), hb = Dot(n, pb - x);
    if (ha >= 0) {
      sum += pa;
      ++k;
    }
    if ((ha >= 0) != (hb >= 0)) {
      sum += pa + (ha / (ha - hb)) * (pb - pa);
      ++k;
    }
  }
  return (1.0 / k) * sum;
}

Status CheckInputs(const EmbreeScene& scene, std::span<const CalcPoint> points,
                   const PointFactorOptions& o) {
  if (scene.get() == nullptr) return InvalidArgumentError("point factors: scene is empty");
  if (!(o.visibility_density >= 0) || !std::isfinite(o.visibility_density)) {
    return InvalidArgumentError(
        "point factors: options.visibility_density is negative or not "
        "finite");
  }
  if (o.max_visibility_grid < 1 || o.max_visibility_grid > 16) {
    return InvalidArgumentError("point factors: options.max_visibility_grid " +
                                std::to_string(o.max_visibility_grid) + " not in [1, 16]");
  }
  if (!(o.min_factor >= 0) || !std::isfinite(o.min_factor)) {
    return InvalidArgumentError("point factors: options.min_factor is negative or not finite");
  }
  if (o.num_threads < 0) return InvalidArgumentError("point factors: options.num_threads < 0");
  if (points.size() > static_cast<std::size_t>(std::numeric_limits<int>::max())) {
    return InvalidArgumentError("point factors: too many points");
  }
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!IsFinite(points[i].position_m) || !IsFinite(points[i].normal) ||
        !(std::abs(Length(points[i].normal) - 1) < 1e-6)) {
      return InvalidArgumentError("point factors: points[" + std::to_string(i) +
                                  "] has a non-finite position or a normal that is not unit");
    }
  }
  return OkStatus();
}

// One worker's queued pairs and their rays.
struct Queue {
  std::vector<RTCRay> rays;
  std::vector<int> patch;       // queued pairs' patches
  std::vector<double> factor;   // their unoccluded factors
  std::vector<int> first, num;  // their rays
};

class PointJob {
 public:
  PointJob(const Mesh& mesh, const PointFactorOptions& o, RTCScene rtc)
      : mesh_(mesh), o_(o), rtc_(rtc) {}

  void Prepare(std::span<const CalcPoint> points);
  // F(x -> j) for every patch j into row.
  void Row(const CalcPoint& x, std::span<float> row, Queue& q);

  std::atomic<int64_t> facing{0}, traced{0}, rays_traced{0};

 private:
  void AddRay(Vec3 org, Vec3 to, Queue& q) const;
  void Flush(std::span<float> row, Queue& q);

  const Mesh& mesh_;
  const PointFactorOptions& o_;
  RTCScene rtc_;
  double tol_ = 0, offset_ = 0;
  std::vector<PatchGeom> g_;
};

void PointJob::Prepare(std::span<const CalcPoint> points) {
  Vec3 lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
  auto add = [&](Vec3 p) {
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
  };
  g_.resize(mesh_.patches.size());
  for (std::size_t i = 0; i < g_.size(); ++i) {
    const Patch& p = mesh_.patches[i];
    PatchGeom& q = g_[i];
    q.c = p.corners_m;
    q.m = p.num_corners;
    q.n = p.normal;
    q.d = Dot(p.normal, p.centroid_m);
    q.centroid = p.centroid_m;
    for (std::size_t a = 0; a < 4; ++a) {
      add(q.c[a]);
      for (std::size_t b = a + 1; b < 4; ++b) {
        q.diameter = std::max(q.diameter, Length(q.c[a] - q.c[b]));
      }
    }
  }
  for (const CalcPoint& x : points) add(x.position_m);
  const double diag = g_.empty() && points.empty() ? 0 : Length(hi - lo);
  // As in form_factors.cc: plane tests to 1e-9 of the scene, ray end points
  // lifted 1e-5 of it off their surfaces (Embree works in float).
  tol_ = 1e-9 * diag;
  offset_ = 1e-5 * diag;
}

void PointJob::AddRay(Vec3 org, Vec3 to, Queue& q) const {
  RTCRay r;
  r.org_x = static_cast<float>(org.x);
  r.org_y = static_cast<float>(org.y);
  r.org_z = static_cast<float>(org.z);
  r.dir_x = static_cast<float>(to.x - org.x);
  r.dir_y = static_cast<float>(to.y - org.y);
  r.dir_z = static_cast<float>(to.z - org.z);
  r.tnear = 0.0f;
  r.tfar = 1.0f;  // the end point is lifted off the patch: reaching it means unoccluded
  r.time = 0.0f;
  r.mask = 0xffffffffu;
  r.id = 0;
  r.flags = 0;
  q.rays.push_back(r);
}

void PointJob::Flush(std::span<float> row, Queue& q) {
  if (q.rays.empty()) return;
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  // Every ray of a row starts at one point: coherent.
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  rtcOccluded1M(rtc_, &ctx, q.rays.data(), static_cast<unsigned>(q.rays.size()), sizeof(RTCRay));
  rays_traced.fetch_add(static_cast<int64_t>(q.rays.size()), std::memory_order_relaxed);
  for (std::size_t p = 0; p < q.patch.size(); ++p) {
    int visible = 0;
    for (int r = q.first[p]; r < q.first[p] + q.num[p]; ++r) {
      visible += q.rays[static_cast<std::size_t>(r)].tfar >= 0 ? 1 : 0;  // -inf on a hit
    }
    row[static_cast<std::size_t>(q.patch[p])] =
        static_cast<float>(q.factor[p] * visible / q.num[p]);
  }
  q.rays.clear();
  q.patch.clear();
  q.factor.clear();
  q.first.clear();
  q.num.clear();
}

void PointJob::Row(const CalcPoint& x, std::span<float> row, Queue& q) {
  const Vec3 org = x.position_m + offset_ * x.normal;
  int64_t facing_here = 0, traced_here = 0;
  for (std::size_t j = 0; j < g_.size(); ++j) {
    const PatchGeom& p = g_[j];
    row[j] = 0.0f;
    if (Dot(p.n, x.position_m) - p.d <= tol_) continue;  // x on or behind j
    double lo = INFINITY, hi = -INFINITY;
    for (int a = 0; a < p.m; ++a) {
      const double h = Dot(x.normal, p.c[static_cast<std::size_t>(a)] - x.position_m);
      lo = std::min(lo, h);
      hi = std::max(hi, h);
    }
    if (hi <= tol_) continue;  // j on or behind x's tangent plane
    ++facing_here;
    const bool clip = lo < 0;
    const double f = clip ? ClippedPointToPolygonFactor(x.position_m, x.normal, p.c.data(), p.m)
                          : PointToPolygonFactor(x.position_m, x.normal, p.c.data(), p.m);
    if (!(f >= o_.min_factor) || !(f > 0)) continue;

    const double near = Length(p.centroid - x.position_m) - 0.5 * p.diameter;
    int k = o_.max_visibility_grid;
    if (near > 0) {
      k = std::clamp(static_cast<int>(std::ceil(o_.visibility_density * p.diameter / near)), 1,
                     o_.max_visibility_grid);
    }
    const int first = static_cast<int>(q.rays.size());
    const Vec3 lift = offset_ * p.n;
    if (k == 1 && !clip) {
      // One ray to the middle of the patch: a far small patch.
      AddRay(org, Bilinear(p, 0.5, 0.5) + lift, q);
    } else if (k > 1) {
      for (int cy = 0; cy < k; ++cy) {
        for (int cx = 0; cx < k; ++cx) {
          // Jittered in the middle 80% of each cell, seeded by the patch and
          // cell (deterministic), as in form_factors.cc.
          const uint64_t h = SplitMix((uint64_t(j) << 16) ^ uint64_t(cy * k + cx));
          const double u = (cx + 0.1 + 0.8 * Unit(h)) / k;
          double v = (cy + 0.1 + 0.8 * Unit(SplitMix(h))) / k;
          if (p.m == 3) v = 1 - std::sqrt(1 - v);  // area-uniform on the collapsed quad
          const Vec3 y = Bilinear(p, u, v);
          // Only the part of j above x's plane carries the clipped factor.
          if (clip && Dot(x.normal, y - x.position_m) <= 0) continue;
          AddRay(org, y + lift, q);
        }
      }
    }
    if (static_cast<int>(q.rays.size()) == first) {
      // A clipped patch with no sample above x's plane: one ray to the mean
      // of the clipped polygon's vertices, inside the visible part and off
      // its edges (a corner would graze the neighbouring surface).
      AddRay(org, ClippedCentre(x.position_m, x.normal, p) + lift, q);
    }
    ++traced_here;
    q.patch.push_back(static_cast<int>(j));
    q.factor.push_back(f);
    q.first.push_back(first);
    q.num.push_back(static_cast<int>(q.rays.size()) - first);
    if (q.rays.size() >= kFlushRays) Flush(row, q);
  }
  Flush(row, q);
  facing.fetch_add(facing_here, std::memory_order_relaxed);
  traced.fetch_add(traced_here, std::memory_order_relaxed);
}

}  // namespace

std::string PointFactorOptions::ToString() const {
  char buf[160];
  std::snprintf(buf, sizeof(buf),
                "visibility_density=%g max_visibility_grid=%d min_factor=%g num_threads=%d",
                visibility_density, max_visibility_grid, min_factor, num_threads);
  return buf;
}

std::string PointFactorStats::ToString() const {
  char buf[192];
  std::snprintf(buf, sizeof(buf),
                "%lld pairs, %lld facing, %lld traced, %lld rays in %.3f s (%.3g pairs/s)",
                static_cast<long long>(pairs), static_cast<long long>(pairs_facing),
                static_cast<long long>(pairs_traced), static_cast<long long>(rays), seconds,
                pairs_per_second());
  return buf;
}

StatusOr<std::vector<float>> ComputePointFactors(const EmbreeScene& scene, const Mesh& mesh,
                                                 std::span<const CalcPoint> points,
                                                 const PointFactorOptions& options,
                                                 const JobHooks& hooks, PointFactorStats* stats) {
  const auto t0 = std::chrono::steady_clock::now();
  RELIGHT_RETURN_IF_ERROR(CheckInputs(scene, points, options));
  const std::size_t m = points.size(), n = mesh.patches.size();
  if (n > 0 && m > std::numeric_limits<std::size_t>::max() / sizeof(float) / n) {
    return ResourceExhaustedError("point factors: " + std::to_string(m) + " x " +
                                  std::to_string(n) + " factors overflow memory");
  }
  std::vector<float> f;
  PointJob job(mesh, options, scene.get());
  try {
    f.assign(m * n, 0.0f);
    job.Prepare(points);
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("point factors: cannot allocate " + std::to_string(m) + " x " +
                                  std::to_string(n) + " factors (" +
                                  std::to_string(m * n * sizeof(float)) + " bytes)");
  }

  std::atomic<int> points_done{0};
  const std::thread::id caller = std::this_thread::get_id();
  const int num_points = static_cast<int>(m);
  ParallelFor(
      0, num_points, kGrain,
      [&](int begin, int end) {
        if (hooks.cancelled()) return;
        Queue q;  // per chunk: a service thread keeps nothing after the job
        q.rays.reserve(kFlushRays + 256);
        for (int i = begin; i < end; ++i) {
          job.Row(points[static_cast<std::size_t>(i)],
                  std::span<float>(f).subspan(static_cast<std::size_t>(i) * n, n), q);
        }
        const int done =
            points_done.fetch_add(end - begin, std::memory_order_relaxed) + (end - begin);
        if (std::this_thread::get_id() == caller) hooks.Report(double(done) / double(num_points));
      },
      options.num_threads);
  if (hooks.cancelled()) return CancelledError("point factors cancelled");
  hooks.Report(1.0);
  if (stats != nullptr) {
    stats->pairs = static_cast<int64_t>(m * n);
    stats->pairs_facing = job.facing.load();
    stats->pairs_traced = job.traced.load();
    stats->rays = job.rays_traced.load();
    stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return f;
}

std::vector<int32_t> SeenColumns(std::span<const float> factors, int num_points, int num_patches) {
  CHECK_EQ(factors.size(), std::size_t(num_points) * std::size_t(num_patches));
  std::vector<uint8_t> seen(std::size_t(num_patches), 0);
  for (int i = 0; i < num_points; ++i) {
    const float* row = factors.data() + std::size_t(i) * std::size_t(num_patches);
    for (int j = 0; j < num_patches; ++j) seen[std::size_t(j)] |= row[j] != 0.0f;
  }
  std::vector<int32_t> columns;
  for (int j = 0; j < num_patches; ++j) {
    if (seen[std::size_t(j)]) columns.push_back(j);
  }
  return columns;
}

void KeepColumns(std::vector<float>* factors, int num_points, int num_patches,
                 std::span<const int32_t> columns) {
  CHECK_EQ(factors->size(), std::size_t(num_points) * std::size_t(num_patches));
  for (std::size_t k = 0; k < columns.size(); ++k) {
    CHECK(columns[k] >= 0 && columns[k] < num_patches && (k == 0 || columns[k - 1] < columns[k]));
  }
  const std::size_t n = std::size_t(num_patches), kept = columns.size();
  float* f = factors->data();
  // Row i moves to i * kept <= i * n, and within a row column k to k <=
  // columns[k]: every read is at or after every earlier write.
  for (std::size_t i = 0; i < std::size_t(num_points); ++i) {
    const float* from = f + i * n;
    float* to = f + i * kept;
    for (std::size_t k = 0; k < kept; ++k) to[k] = from[columns[k]];
  }
  factors->resize(std::size_t(num_points) * kept);
  factors->shrink_to_fit();
}

namespace {

// The most columns the streaming kernel gathers at once.
constexpr int kStreamWidth = 6;

// out (m x width, row-major) = F (m x k, row-major) x V (k x width,
// row-major) streaming F once: per pair of points, the dot products of their
// rows with the six columns of vt (V transposed and zero-padded to 6 x k; it
// stays in cache). A GEMM of so few columns packs and pads F and runs 5 to 8
// times the time of reading it; this is within about twice of it. Twelve
// accumulators, two rows and one column of vt: 15 of the 16 ymm registers.
// Compiled for AVX2 + FMA and used only where the CPU has them (GatherInto
// checks).
__attribute__((target("avx2,fma"))) inline float Hsum(__m256 v) {
  const __m128 q = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  const __m128 h = _mm_add_ps(q, _mm_movehl_ps(q, q));
  return _mm_cvtss_f32(_mm_add_ss(h, _mm_shuffle_ps(h, h, 1)));
}

__attribute__((target("avx2,fma"))) void StreamGatherAvx2(const float* f, int m, int k,
                                                          const float* vt, int width, float* out) {
  const std::size_t ks = std::size_t(k);
  const float* v[kStreamWidth];
  for (int c = 0; c < kStreamWidth; ++c) v[c] = vt + std::size_t(c) * ks;
  for (int i = 0; i < m; i += 2) {
    const float* r0 = f + std::size_t(i) * ks;
    const float* r1 = i + 1 < m ? r0 + ks : r0;
    __m256 a0 = _mm256_setzero_ps(), a1 = a0, a2 = a0, a3 = a0, a4 = a0, a5 = a0;
    __m256 b0 = a0, b1 = a0, b2 = a0, b3 = a0, b4 = a0, b5 = a0;
    int j = 0;
    for (; j + 8 <= k; j += 8) {
      const __m256 x = _mm256_loadu_ps(r0 + j), y = _mm256_loadu_ps(r1 + j);
      __m256 w = _mm256_loadu_ps(v[0] + j);
      a0 = _mm256_fmadd_ps(x, w, a0);
      b0 = _mm256_fmadd_ps(y, w, b0);
      w = _mm256_loadu_ps(v[1] + j);
      a1 = _mm256_fmadd_ps(x, w, a1);
      b1 = _mm256_fmadd_ps(y, w, b1);
      w = _mm256_loadu_ps(v[2] + j);
      a2 = _mm256_fmadd_ps(x, w, a2);
      b2 = _mm256_fmadd_ps(y, w, b2);
      w = _mm256_loadu_ps(v[3] + j);
      a3 = _mm256_fmadd_ps(x, w, a3);
      b3 = _mm256_fmadd_ps(y, w, b3);
      w = _mm256_loadu_ps(v[4] + j);
      a4 = _mm256_fmadd_ps(x, w, a4);
      b4 = _mm256_fmadd_ps(y, w, b4);
      w = _mm256_loadu_ps(v[5] + j);
      a5 = _mm256_fmadd_ps(x, w, a5);
      b5 = _mm256_fmadd_ps(y, w, b5);
    }
    const float sa[kStreamWidth] = {Hsum(a0), Hsum(a1), Hsum(a2), Hsum(a3), Hsum(a4), Hsum(a5)};
    const float sb[kStreamWidth] = {Hsum(b0), Hsum(b1), Hsum(b2), Hsum(b3), Hsum(b4), Hsum(b5)};
    for (int c = 0; c < width; ++c) {
      float s0 = sa[c], s1 = sb[c];
      for (int jj = j; jj < k; ++jj) {
        s0 += r0[jj] * v[c][jj];
        s1 += r1[jj] * v[c][jj];
      }
      out[std::size_t(i) * std::size_t(width) + std::size_t(c)] = s0;
      if (i + 1 < m) out[std::size_t(i + 1) * std::size_t(width) + std::size_t(c)] = s1;
    }
  }
}

}  // namespace

Status GatherInto(std::span<const float> factors, int num_points, int num_columns,
                  std::span<const float> values, int width, std::span<float> out) {
  if (num_points < 0 || num_columns < 0 || width < 1 ||
      factors.size() != std::size_t(num_points) * std::size_t(num_columns) ||
      values.size() != std::size_t(width) * std::size_t(num_columns) ||
      out.size() != std::size_t(width) * std::size_t(num_points)) {
    return InvalidArgumentError(
        "gather: " + std::to_string(factors.size()) + " factors, " + std::to_string(values.size()) +
        " values and " + std::to_string(out.size()) + " outputs do not fit " +
        std::to_string(num_points) + " points x " + std::to_string(num_columns) + " patches x " +
        std::to_string(width));
  }
  if (num_points == 0) return OkStatus();
  if (num_columns == 0) {
    std::fill(out.begin(), out.end(), 0.0f);
    return OkStatus();
  }
  if (width <= kStreamWidth && CpuHasAvx2Fma()) {
    thread_local std::vector<float> vt;
    vt.assign(std::size_t(kStreamWidth) * std::size_t(num_columns), 0.0f);
    for (std::size_t r = 0; r < std::size_t(num_columns); ++r) {
      for (std::size_t c = 0; c < std::size_t(width); ++c) {
        vt[c * std::size_t(num_columns) + r] = values[r * std::size_t(width) + c];
      }
    }
    // Large gathers (a relight's grid) on every core: the pass is bound by
    // one core's share of the memory bandwidth. Parts start at even rows.
    const std::size_t work = std::size_t(num_points) * std::size_t(num_columns);
    const int parts = work < (std::size_t{1} << 20) ? 1 : 2 * HardwareThreads();
    const int rows = ((num_points + parts - 1) / parts + 1) & ~1;
    const float* v = vt.data();  // (a thread_local named in the task would be the helper's own)
    RunOnAllCores(parts, [&](int p) {
      const int begin = std::min(num_points, p * rows), end = std::min(num_points, begin + rows);
      if (begin >= end) return;
      StreamGatherAvx2(factors.data() + std::size_t(begin) * std::size_t(num_columns), end - begin,
                       num_columns, v, width, out.data() + std::size_t(begin) * std::size_t(width));
    });
    return OkStatus();
  }
  // Column-major view: E^T (width x m) = V^T (width x k, ld width) x F^T
  // (k x m, ld k), the row-major F read as its transpose.
  blas::Ops<float>::gemm('N', 'N', width, num_points, num_columns, 1.0f, values.data(), width,
                         factors.data(), num_columns, 0.0f, out.data(), width);
  return OkStatus();
}

StatusOr<std::vector<float>> GatherIlluminance(std::span<const float> factors, int num_points,
                                               int num_patches, std::span<const float> radiosity) {
  std::vector<float> e(3 * std::size_t(std::max(num_points, 0)), 0.0f);
  RELIGHT_RETURN_IF_ERROR(GatherInto(factors, num_points, num_patches, radiosity, 3, e));
  return e;
}

}  // namespace relight::engine
