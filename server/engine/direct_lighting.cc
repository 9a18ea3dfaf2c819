#include "server/engine/direct_lighting.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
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
  const Mesh& mesh;
  const Photometry& photometry;
  const DirectOptions& o;
  LuminaireFrame frame;
  Vec3 position;
  double scale = 0;        // multiplier x tilt factor
  double offset_m = 0;     // ray origins lifted off their patch
  double near_size_m = 0;  // the opening's size; 0: always a point source
  // sources[n]: the source points for n opening cells per side (sources[1]
  // is the position itself).
  std::vector<std::vector<Vec3>> sources;
};

// One chunk's rays, their contributions and the patches they go to.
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
    // A patch's rays start close together and go to one point (or a small
    // opening): coherent.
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

// Queues the rays of patch i (its unoccluded contributions) into `queue`,
// accumulating into acc[slot]. Returns the number of receiver points used.
int LightPatch(const Pass& pass, int i, int slot, RayQueue& queue, std::vector<double>& acc,
               std::vector<ReceiverPoint>& points) {
  const Patch& p = pass.mesh.patches[static_cast<std::size_t>(i)];
  const double diameter = Diameter(p);
  const double dist = Length(p.centroid_m - pass.position);
  // The nearest the patch can come to the luminaire's position.
  const double near = dist - 0.5 * diameter;
  const DirectOptions& o = pass.o;

  int n = 1;  // opening cells per side
  if (pass.near_size_m > 0 && near < o.near_field_factor * pass.near_size_m) {
    n = near > 0 ? static_cast<int>(std::ceil(o.near_field_factor * pass.near_size_m / near))
                 : o.opening_grid;
    n = std::clamp(n, 2, o.opening_grid);
  }
  const std::vector<Vec3>& sources = pass.sources[static_cast<std::size_t>(n)];

  // Every source point on or behind the patch's plane: nothing reaches the
  // front (the opening reaches at most its half-extent off the position).
  double reach = 0;
  if (n > 1) {
    const LuminousOpening& op = pass.photometry.opening();
    reach = op.circular ? 0.5 * op.length_m
                        : 0.5 * (std::abs(Dot(p.normal, pass.frame.u)) * op.length_m +
                                 std::abs(Dot(p.normal, pass.frame.v)) * op.width_m);
  }
  if (Dot(p.normal, pass.position - p.centroid_m) + reach <= 0) return 0;

  int k = o.max_receiver_grid;
  if (near > 0) {
    k = std::clamp(static_cast<int>(std::ceil(o.receiver_density * diameter / near)), 1,
                   o.max_receiver_grid);
  }
  ReceiverPoints(p, k, points);
  const double share = pass.scale / static_cast<double>(sources.size());
  for (const ReceiverPoint& rp : points) {
    const Vec3 org = rp.x + pass.offset_m * p.normal;
    for (const Vec3& s : sources) {
      const Vec3 to_source = s - rp.x;
      const double r2 = Dot(to_source, to_source);
      if (!(r2 > 0)) continue;
      const double r = std::sqrt(r2);
      const Vec3 toward = (1.0 / r) * to_source;
      const double cos_receiver = Dot(p.normal, toward);
      if (cos_receiver <= 0) continue;  // the back of a patch receives nothing
      const double intensity = pass.photometry.Intensity(pass.frame.ToLocal(-1.0 * toward));
      if (!(intensity > 0)) continue;
      const double value = rp.weight * share * intensity * cos_receiver / r2;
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
  return static_cast<int>(points.size());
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

  Pass pass{scene.get(), mesh, photometry, options, FrameOf(pose), pose.position_m, 0, 0, 0, {}};
  const double tilt_deg = std::acos(std::clamp(-pass.frame.w.z, -1.0, 1.0)) / kDeg;
  pass.scale = multiplier * photometry.TiltFactor(tilt_deg);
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

  std::atomic<uint64_t> rays{0}, receiver_points{0};
  std::atomic<int> patches_done{0};
  std::atomic<int64_t> trace_ns{0};
  const std::thread::id caller = std::this_thread::get_id();
  if (pass.scale > 0 && photometry.max_intensity_cd() > 0) {
    ParallelFor(0, num_patches, kGrain, [&](int begin, int end) {
      if (hooks.cancelled()) return;
      RayQueue queue(pass.rtc);
      std::vector<double> acc(static_cast<std::size_t>(end - begin), 0.0);
      std::vector<ReceiverPoint> points;
      uint64_t used = 0;
      for (int i = begin; i < end; ++i) {
        used += static_cast<uint64_t>(LightPatch(pass, i, i - begin, queue, acc, points));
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
      const int done =
          patches_done.fetch_add(end - begin, std::memory_order_relaxed) + (end - begin);
      if (std::this_thread::get_id() == caller) hooks.Report(double(done) / double(num_patches));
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
  return out;
}

}  // namespace relight::engine
