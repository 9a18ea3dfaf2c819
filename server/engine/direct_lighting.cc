#include "server/engine/direct_lighting.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <thread>

#include "server/engine/parallel.h"

namespace relight::engine {
namespace {

constexpr double kDeg = std::numbers::pi / 180;
// Rays per rtcOccluded1M call, as in form_factors.cc: amortizes the call and
// stays in L2.
constexpr std::size_t kFlushRays = 1024;
// Patches per ParallelFor chunk: a chunk is at most a few milliseconds even
// where every patch is in the near field, so cancel and progress stay prompt.
constexpr int kGrain = 32;
// Aims closer than this (1 - cos) to +z take the documented half turn: the
// smallest rotation from -z is undefined at +z and ill-conditioned next to it.
constexpr double kAntiParallel = 1e-12;

Status CheckInputs(const EmbreeScene& scene, const LuminairePose& pose, double multiplier,
                   const DirectOptions& o) {
  if (scene.get() == nullptr) return InvalidArgumentError("direct lighting: scene is empty");
  if (!IsFinite(pose.position_m)) {
    return InvalidArgumentError("direct lighting: pose.position_m " + pose.position_m.ToString() +
                                " is not finite");
  }
  if (!IsFinite(pose.aim) || !(Length(pose.aim) > 0)) {
    return InvalidArgumentError("direct lighting: pose.aim " + pose.aim.ToString() +
                                " is not a finite non-zero vector");
  }
  if (!std::isfinite(pose.spin_deg)) {
    return InvalidArgumentError("direct lighting: pose.spin_deg is not finite");
  }
  if (!std::isfinite(multiplier) || multiplier < 0) {
    return InvalidArgumentError("direct lighting: multiplier " + std::to_string(multiplier) +
                                " is negative or not finite");
  }
  if (!std::isfinite(o.near_field_factor) || o.near_field_factor < 0) {
    return InvalidArgumentError("direct lighting: options.near_field_factor " +
                                std::to_string(o.near_field_factor) + " is negative or not finite");
  }
  if (!std::isfinite(o.receiver_density) || o.receiver_density < 0) {
    return InvalidArgumentError("direct lighting: options.receiver_density " +
                                std::to_string(o.receiver_density) + " is negative or not finite");
  }
  if (o.max_receiver_grid < 1 || o.max_receiver_grid > 16) {
    return InvalidArgumentError("direct lighting: options.max_receiver_grid " +
                                std::to_string(o.max_receiver_grid) + " not in [1, 16]");
  }
  if (o.opening_grid < 1 || o.opening_grid > 32) {
    return InvalidArgumentError("direct lighting: options.opening_grid " +
                                std::to_string(o.opening_grid) + " not in [1, 32]");
  }
  return OkStatus();
}

// Shirley and Chiu's concentric map of [-1, 1]^2 onto the unit disc: equal
// areas to equal areas, so equal-weight cells stay equal-weight.
std::pair<double, double> ConcentricDisc(double a, double b) {
  if (a == 0 && b == 0) return {0, 0};
  double r, phi;
  if (std::abs(a) > std::abs(b)) {
    r = a;
    phi = (std::numbers::pi / 4) * (b / a);
  } else {
    r = b;
    phi = std::numbers::pi / 2 - (std::numbers::pi / 4) * (a / b);
  }
  return {r * std::cos(phi), r * std::sin(phi)};
}

// The source points for n opening cells per side, in scene coordinates:
// midpoints of equal-area cells of the opening rectangle (u x length, v x
// width) or disc, in the plane through the position perpendicular to w. A
// zero side collapses to one point along it (a linear source).
std::vector<Vec3> OpeningPoints(const LuminousOpening& o, const LuminaireFrame& f, Vec3 position,
                                int n) {
  std::vector<Vec3> points;
  if (o.circular) {
    const double radius = 0.5 * o.length_m;
    for (int b = 0; b < n; ++b) {
      for (int a = 0; a < n; ++a) {
        const auto [x, y] = ConcentricDisc(2 * (a + 0.5) / n - 1, 2 * (b + 0.5) / n - 1);
        points.push_back(position + (radius * x) * f.u + (radius * y) * f.v);
      }
    }
    return points;
  }
  const int nu = o.length_m > 0 ? n : 1, nv = o.width_m > 0 ? n : 1;
  for (int b = 0; b < nv; ++b) {
    for (int a = 0; a < nu; ++a) {
      const double x = o.length_m * ((a + 0.5) / nu - 0.5);
      const double y = o.width_m * ((b + 0.5) / nv - 0.5);
      points.push_back(position + x * f.u + y * f.v);
    }
  }
  return points;
}

struct ReceiverPoint {
  Vec3 x;
  double weight;  // share of the patch area; a patch's weights sum to 1
};

// k x k points over the patch, each carrying its cell's area: bilinear cells
// of a quad (the midpoint Jacobian is exact for a planar quad's cells), the
// k^2 similar sub-triangles of a triangle (equal areas, at their centroids).
void ReceiverPoints(const Patch& p, int k, std::vector<ReceiverPoint>& out) {
  out.clear();
  const std::array<Vec3, 4>& c = p.corners_m;
  if (p.num_corners == 3) {
    const double w = 1.0 / (k * k);
    const Vec3 e1 = c[1] - c[0], e2 = c[2] - c[0];
    auto at = [&](double a, double b) { return c[0] + (a / k) * e1 + (b / k) * e2; };
    for (int a = 0; a < k; ++a) {
      for (int b = 0; a + b < k; ++b) {
        out.push_back({at(a + 1.0 / 3, b + 1.0 / 3), w});                     // upright
        if (a + b < k - 1) out.push_back({at(a + 2.0 / 3, b + 2.0 / 3), w});  // inverted
      }
    }
    return;
  }
  double sum = 0;
  for (int cy = 0; cy < k; ++cy) {
    for (int cx = 0; cx < k; ++cx) {
      const double u = (cx + 0.5) / k, v = (cy + 0.5) / k;
      const Vec3 x =
          ((1 - u) * (1 - v)) * c[0] + (u * (1 - v)) * c[1] + (u * v) * c[2] + ((1 - u) * v) * c[3];
      const Vec3 pu = (1 - v) * (c[1] - c[0]) + v * (c[2] - c[3]);
      const Vec3 pv = (1 - u) * (c[3] - c[0]) + u * (c[2] - c[1]);
      const double w = Length(Cross(pu, pv));
      out.push_back({x, w});
      sum += w;
    }
  }
  for (ReceiverPoint& r : out) r.weight = sum > 0 ? r.weight / sum : 1.0 / (k * k);
}

double Diameter(const Patch& p) {
  double d = 0;
  for (std::size_t a = 0; a < 4; ++a) {
    for (std::size_t b = a + 1; b < 4; ++b) {
      d = std::max(d, Length(p.corners_m[a] - p.corners_m[b]));
    }
  }
  return d;
}

// Everything a worker needs, constant during the pass.
struct Pass {
  RTCScene rtc;
  const Photometry& photometry;
  const DirectOptions& o;
  LuminaireFrame frame;
  Vec3 position;
  double scale = 0;        // multiplier x tilt factor
  double offset_m = 0;     // ray origins lifted off their receivers
  double near_size_m = 0;  // the opening's size; 0: always a point source
  // sources[n]: the source points for n opening cells per side (sources[1]
  // is the position itself).
  std::vector<std::vector<Vec3>> sources;
};

// One chunk's rays, their contributions and the receivers they go to.
class RayQueue {
 public:
  explicit RayQueue(RTCScene rtc) : rtc_(rtc) {
    rays_.reserve(kFlushRays);
    value_.reserve(kFlushRays);
    target_.reserve(kFlushRays);
  }
  void Add(Vec3 org, Vec3 dir, float tfar, double value, int target, std::vector<double>& acc) {
    RTCRay r;
    r.org_x = static_cast<float>(org.x);
    r.org_y = static_cast<float>(org.y);
    r.org_z = static_cast<float>(org.z);
    r.dir_x = static_cast<float>(dir.x);
    r.dir_y = static_cast<float>(dir.y);
    r.dir_z = static_cast<float>(dir.z);
    r.tnear = 0.0f;
    r.tfar = tfar;
    r.time = 0.0f;
    r.mask = 0xffffffffu;
    r.id = 0;
    r.flags = 0;
    rays_.push_back(r);
    value_.push_back(value);
    target_.push_back(target);
    if (rays_.size() >= kFlushRays) Flush(acc);
  }
  void Flush(std::vector<double>& acc) {
    if (rays_.empty()) return;
    const auto t0 = std::chrono::steady_clock::now();
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    // A receiver's rays start close together and go to one point (or a
    // small opening): coherent.
    ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    rtcOccluded1M(rtc_, &ctx, rays_.data(), static_cast<unsigned>(rays_.size()), sizeof(RTCRay));
    trace_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    rays += rays_.size();
    for (std::size_t r = 0; r < rays_.size(); ++r) {
      // Embree sets tfar to -inf on a hit.
      if (rays_[r].tfar >= 0) acc[static_cast<std::size_t>(target_[r])] += value_[r];
    }
    rays_.clear();
    value_.clear();
    target_.clear();
  }

  uint64_t rays = 0;
  double trace_seconds = 0;

 private:
  RTCScene rtc_;
  std::vector<RTCRay> rays_;
  std::vector<double> value_;
  std::vector<int> target_;
};

// Opening cells per side for a receiver at least `near` from the position.
int OpeningCells(const Pass& pass, double near) {
  const DirectOptions& o = pass.o;
  int n = 1;
  if (pass.near_size_m > 0 && near < o.near_field_factor * pass.near_size_m) {
    n = near > 0 ? static_cast<int>(std::ceil(o.near_field_factor * pass.near_size_m / near))
                 : o.opening_grid;
    n = std::clamp(n, 2, o.opening_grid);
  }
  return n;
}

// False when every source point of an n-cell opening lies on or behind the
// plane through `x` with unit normal `normal`: nothing reaches the front (the
// opening reaches at most its half-extent off the position).
bool SourceInFront(const Pass& pass, Vec3 x, Vec3 normal, int n) {
  double reach = 0;
  if (n > 1) {
    const LuminousOpening& op = pass.photometry.opening();
    reach = op.circular ? 0.5 * op.length_m
                        : 0.5 * (std::abs(Dot(normal, pass.frame.u)) * op.length_m +
                                 std::abs(Dot(normal, pass.frame.v)) * op.width_m);
  }
  return Dot(normal, pass.position - x) + reach > 0;
}

// The per-point kernel shared by patches and calculation points: queues the
// rays from receiver point x (unit normal `normal`, carrying `weight` of its
// receiver) to every source point, accumulating into acc[slot].
void LightPoint(const Pass& pass, Vec3 x, Vec3 normal, double weight,
                const std::vector<Vec3>& sources, int slot, RayQueue& queue,
                std::vector<double>& acc) {
  const double share = pass.scale / static_cast<double>(sources.size());
  const Vec3 org = x + pass.offset_m * normal;
  for (const Vec3& s : sources) {
    const Vec3 to_source = s - x;
    const double r2 = Dot(to_source, to_source);
    if (!(r2 > 0)) continue;
    const double r = std::sqrt(r2);
    const Vec3 toward = (1.0 / r) * to_source;
    const double cos_receiver = Dot(normal, toward);
    if (cos_receiver <= 0) continue;  // the back of a receiver gets nothing
    const double intensity = pass.photometry.Intensity(pass.frame.ToLocal(-1.0 * toward));
    if (!(intensity > 0)) continue;
    const double value = weight * share * intensity * cos_receiver / r2;
    // Stop short of the source point: it may sit on a ceiling or inside
    // a modelled housing's opening face.
    const Vec3 seg = s - org;
    const double len = Length(seg);
    const double tfar = len * (1 - 1e-4) - pass.offset_m;
    if (!(tfar > 0)) {
      acc[static_cast<std::size_t>(slot)] += value;
      continue;
    }
    queue.Add(org, (1.0 / len) * seg, static_cast<float>(tfar), value, slot, acc);
  }
}

// Queues the rays of patch p (its unoccluded contributions) into `queue`,
// accumulating into acc[slot]. Returns the number of receiver points used.
int LightPatch(const Pass& pass, const Patch& p, int slot, RayQueue& queue,
               std::vector<double>& acc, std::vector<ReceiverPoint>& points) {
  const double diameter = Diameter(p);
  const double dist = Length(p.centroid_m - pass.position);
  // The nearest the patch can come to the luminaire's position.
  const double near = dist - 0.5 * diameter;
  const DirectOptions& o = pass.o;
  const int n = OpeningCells(pass, near);
  if (!SourceInFront(pass, p.centroid_m, p.normal, n)) return 0;

  int k = o.max_receiver_grid;
  if (near > 0) {
    k = std::clamp(static_cast<int>(std::ceil(o.receiver_density * diameter / near)), 1,
                   o.max_receiver_grid);
  }
  ReceiverPoints(p, k, points);
  const std::vector<Vec3>& sources = pass.sources[static_cast<std::size_t>(n)];
  for (const ReceiverPoint& rp : points) {
    LightPoint(pass, rp.x, p.normal, rp.weight, sources, slot, queue, acc);
  }
  return static_cast<int>(points.size());
}

// A calculation point: one receiver point, its own distance for the near
// field. Returns 1 (receiver points used) or 0 when the source is behind it.
int LightCalcPoint(const Pass& pass, const CalcPoint& c, int slot, RayQueue& queue,
                   std::vector<double>& acc) {
  const int n = OpeningCells(pass, Length(c.position_m - pass.position));
  if (!SourceInFront(pass, c.position_m, c.normal, n)) return 0;
  LightPoint(pass, c.position_m, c.normal, 1.0, pass.sources[static_cast<std::size_t>(n)], slot,
             queue, acc);
  return 1;
}

// The pass's constants for `pose`; offset_m is left to the caller.
Pass MakePass(const EmbreeScene& scene, const Photometry& photometry, const LuminairePose& pose,
              double multiplier, const DirectOptions& options) {
  Pass pass{scene.get(), photometry, options, FrameOf(pose), pose.position_m, 0, 0, 0, {}};
  const double tilt_deg = std::acos(std::clamp(-pass.frame.w.z, -1.0, 1.0)) / kDeg;
  pass.scale = multiplier * photometry.TiltFactor(tilt_deg);
  if (options.opening_grid > 1 && options.near_field_factor > 0) {
    pass.near_size_m = photometry.opening().size_m();
  }
  const int max_n = pass.near_size_m > 0 ? options.opening_grid : 1;
  pass.sources.resize(static_cast<std::size_t>(max_n) + 1);
  pass.sources[1] = {pose.position_m};
  for (int n = 2; n <= max_n; ++n) {
    pass.sources[static_cast<std::size_t>(n)] =
        OpeningPoints(photometry.opening(), pass.frame, pose.position_m, n);
  }
  return pass;
}

// Runs light(i, slot, queue, acc, points) (returning receiver points used)
// over receivers [0, count) in parallel chunks, into out[0, count).
template <typename Light>
Status RunPass(const Pass& pass, int count, const JobHooks& hooks, DirectStats* stats,
               std::chrono::steady_clock::time_point t0, std::vector<float>& out, Light&& light) {
  std::atomic<uint64_t> rays{0}, receiver_points{0};
  std::atomic<int> done_count{0};
  std::atomic<int64_t> trace_ns{0};
  const std::thread::id caller = std::this_thread::get_id();
  if (pass.scale > 0 && pass.photometry.max_intensity_cd() > 0) {
    ParallelFor(0, count, kGrain, [&](int begin, int end) {
      if (hooks.cancelled()) return;
      RayQueue queue(pass.rtc);
      std::vector<double> acc(static_cast<std::size_t>(end - begin), 0.0);
      std::vector<ReceiverPoint> points;
      uint64_t used = 0;
      for (int i = begin; i < end; ++i) {
        used += static_cast<uint64_t>(light(i, i - begin, queue, acc, points));
      }
      queue.Flush(acc);
      for (int i = begin; i < end; ++i) {
        out[static_cast<std::size_t>(i)] =
            static_cast<float>(acc[static_cast<std::size_t>(i - begin)]);
      }
      rays.fetch_add(queue.rays, std::memory_order_relaxed);
      receiver_points.fetch_add(used, std::memory_order_relaxed);
      trace_ns.fetch_add(static_cast<int64_t>(queue.trace_seconds * 1e9),
                         std::memory_order_relaxed);
      const int done = done_count.fetch_add(end - begin, std::memory_order_relaxed) + (end - begin);
      if (std::this_thread::get_id() == caller) hooks.Report(double(done) / double(count));
    });
  }
  if (hooks.cancelled()) return CancelledError("direct lighting cancelled");
  hooks.Report(1.0);
  if (stats != nullptr) {
    stats->shadow_rays = rays.load();
    stats->receiver_points = receiver_points.load();
    stats->trace_seconds = double(trace_ns.load()) * 1e-9;
    stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return OkStatus();
}

}  // namespace

LuminaireFrame FrameOf(const LuminairePose& pose) {
  const Vec3 w = Normalize(pose.aim);
  Vec3 u0;
  if (1 - w.z < kAntiParallel) {
    u0 = {1, 0, 0};  // the half turn about x keeps +x
  } else {
    // Rodrigues for the rotation taking a = -z to w, applied to +x: with
    // k = a x w = (w.y, -w.x, 0) and cos = a . w = -w.z,
    // R x = cos x + k x x + k (k . x) / (1 + cos).
    const double c = 1 - w.z;
    u0 = {-w.z + w.y * w.y / c, -w.x * w.y / c, w.x};
  }
  u0 = Normalize(u0);
  const Vec3 v0 = Cross(u0, w);
  // Counter-clockwise seen looking along the aim turns u towards v = u x w.
  const double s = std::sin(pose.spin_deg * kDeg), co = std::cos(pose.spin_deg * kDeg);
  LuminaireFrame f;
  f.w = w;
  f.u = co * u0 + s * v0;
  f.v = Cross(f.u, w);
  return f;
}

double IntensityToward(const Photometry& photometry, const LuminairePose& pose, Vec3 d) {
  const LuminaireFrame f = FrameOf(pose);
  const double tilt_deg = std::acos(std::clamp(-f.w.z, -1.0, 1.0)) / kDeg;
  return photometry.Intensity(f.ToLocal(d)) * photometry.TiltFactor(tilt_deg);
}

std::string DirectStats::ToString() const {
  char buf[192];
  std::snprintf(buf, sizeof(buf),
                "%llu receiver points, %llu shadow rays in %.3f s (%.3f s in Embree, %.2f Mrays/s "
                "per core)",
                static_cast<unsigned long long>(receiver_points),
                static_cast<unsigned long long>(shadow_rays), seconds, trace_seconds,
                trace_seconds > 0 ? double(shadow_rays) / trace_seconds * 1e-6 : 0.0);
  return buf;
}

StatusOr<std::vector<float>> DirectIlluminance(const EmbreeScene& scene, const Mesh& mesh,
                                               const Photometry& photometry,
                                               const LuminairePose& pose, double multiplier,
                                               const DirectOptions& options, const JobHooks& hooks,
                                               DirectStats* stats) {
  const auto t0 = std::chrono::steady_clock::now();
  RELIGHT_RETURN_IF_ERROR(CheckInputs(scene, pose, multiplier, options));
  const int num_patches = mesh.num_patches();
  std::vector<float> out(static_cast<std::size_t>(num_patches), 0.0f);

  Pass pass = MakePass(scene, photometry, pose, multiplier, options);
  Vec3 lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
  for (const Patch& p : mesh.patches) {
    for (const Vec3& c : p.corners_m) {
      lo = {std::min(lo.x, c.x), std::min(lo.y, c.y), std::min(lo.z, c.z)};
      hi = {std::max(hi.x, c.x), std::max(hi.y, c.y), std::max(hi.z, c.z)};
    }
  }
  // As in form_factors.cc: Embree works in float (about 6e-8 relative), so
  // ray origins are lifted by 1e-5 of the scene off their own triangles.
  pass.offset_m = num_patches > 0 ? 1e-5 * Length(hi - lo) : 0;
  RELIGHT_RETURN_IF_ERROR(RunPass(pass, num_patches, hooks, stats, t0, out,
                                  [&](int i, int slot, RayQueue& queue, std::vector<double>& acc,
                                      std::vector<ReceiverPoint>& points) {
                                    return LightPatch(pass,
                                                      mesh.patches[static_cast<std::size_t>(i)],
                                                      slot, queue, acc, points);
                                  }));
  return out;
}

StatusOr<std::vector<float>> DirectIlluminanceAtPoints(const EmbreeScene& scene,
                                                       std::span<const CalcPoint> points,
                                                       const Photometry& photometry,
                                                       const LuminairePose& pose, double multiplier,
                                                       const DirectOptions& options,
                                                       const JobHooks& hooks, DirectStats* stats) {
  const auto t0 = std::chrono::steady_clock::now();
  RELIGHT_RETURN_IF_ERROR(CheckInputs(scene, pose, multiplier, options));
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!IsFinite(points[i].position_m) || !IsFinite(points[i].normal) ||
        !(std::abs(Length(points[i].normal) - 1) < 1e-6)) {
      return InvalidArgumentError("direct lighting: points[" + std::to_string(i) +
                                  "] has a non-finite position or a normal that is not unit");
    }
  }
  if (points.size() > static_cast<std::size_t>(std::numeric_limits<int>::max())) {
    return InvalidArgumentError("direct lighting: too many points");
  }
  const int num_points = static_cast<int>(points.size());
  std::vector<float> out(points.size(), 0.0f);
  Pass pass = MakePass(scene, photometry, pose, multiplier, options);
  // The same lift as for patches, 1e-5 of the scene's (and points') extent.
  RTCBounds b;
  rtcGetSceneBounds(scene.get(), &b);
  Vec3 lo{b.lower_x, b.lower_y, b.lower_z}, hi{b.upper_x, b.upper_y, b.upper_z};
  if (!(b.lower_x <= b.upper_x)) lo = hi = points.empty() ? Vec3{} : points[0].position_m;
  for (const CalcPoint& c : points) {
    lo = {std::min(lo.x, c.position_m.x), std::min(lo.y, c.position_m.y),
          std::min(lo.z, c.position_m.z)};
    hi = {std::max(hi.x, c.position_m.x), std::max(hi.y, c.position_m.y),
          std::max(hi.z, c.position_m.z)};
  }
  pass.offset_m = 1e-5 * Length(hi - lo);
  RELIGHT_RETURN_IF_ERROR(RunPass(
      pass, num_points, hooks, stats, t0, out,
      [&](int i, int slot, RayQueue& queue, std::vector<double>& acc, std::vector<ReceiverPoint>&) {
        return LightCalcPoint(pass, points[static_cast<std::size_t>(i)], slot, queue, acc);
      }));
  return out;
}

}  // namespace relight::engine
