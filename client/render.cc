#include "client/render.h"

#include <embree3/rtcore.h>
#include <png.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numbers>
#include <thread>

#include "server/common/vec3.h"
#include "server/engine/embree_scene.h"

namespace relight::client {
namespace {

// Each patch is one triangle, or a quad split as (0,1,2) + (0,2,3): the same
// split EmbreeScene::Build makes, so primitive k maps to (patch, half).
struct TriangleRef {
  int patch;
  int corner[3];  // indices into the patch's 4 corners
};

std::vector<TriangleRef> Triangles(const Patches& p) {
  std::vector<TriangleRef> t;
  t.reserve(2 * static_cast<std::size_t>(p.num_patches));
  for (int i = 0; i < p.num_patches; ++i) {
    t.push_back({i, {0, 1, 2}});
    if (!p.is_triangle(i)) t.push_back({i, {0, 2, 3}});
  }
  return t;
}

// The patches as an engine scene: the vertex map's vertices, one face per
// patch (its surface is irrelevant to ray casting).
engine::Scene PatchScene(const Patches& p) {
  engine::Scene s;
  s.vertices_m.reserve(static_cast<std::size_t>(p.num_vertices()));
  for (int v = 0; v < p.num_vertices(); ++v) {
    const auto i = 3 * static_cast<std::size_t>(v);
    s.vertices_m.push_back(
        {p.vertex_positions[i], p.vertex_positions[i + 1], p.vertex_positions[i + 2]});
  }
  s.faces.reserve(static_cast<std::size_t>(p.num_patches));
  for (int i = 0; i < p.num_patches; ++i) {
    engine::Face f;
    f.num_vertices = p.is_triangle(i) ? 3 : 4;
    for (int k = 0; k < 4; ++k) {
      f.vertex[static_cast<std::size_t>(k)] = static_cast<int32_t>(
          p.patch_vertices[4 * static_cast<std::size_t>(i) + static_cast<std::size_t>(k)]);
    }
    s.faces.push_back(f);
  }
  return s;
}

float Luminance(const float* rgb) { return 0.2126f * rgb[0] + 0.7152f * rgb[1] + 0.0722f * rgb[2]; }

// The camera's orthonormal frame and the image plane's scale: the ray of
// image-plane coordinates (u, v) is forward + u right + v up, u in
// [-tan_half * aspect, +tan_half * aspect] left to right and v in
// [-tan_half, +tan_half] bottom to top. Render and Project share it.
struct CameraFrame {
  Vec3 eye, forward, right, up;
  double tan_half = 0, aspect = 1;
};

StatusOr<CameraFrame> FrameOf(const Camera& camera, int width, int height) {
  CameraFrame f;
  f.eye = camera.eye;
  f.forward = Normalize(camera.target - camera.eye);
  f.right = Normalize(Cross(f.forward, camera.up));
  if (!std::isfinite(f.forward.x + f.right.x + f.right.y + f.right.z) || Length(f.right) < 0.5) {
    return InvalidArgumentError("camera: eye, target and up must not be collinear");
  }
  if (!(camera.vertical_fov_deg > 0 && camera.vertical_fov_deg < 179)) {
    return InvalidArgumentError("camera: vertical field of view " +
                                std::to_string(camera.vertical_fov_deg) +
                                " must be in (0, 179) degrees");
  }
  f.up = Cross(f.right, f.forward);
  f.tan_half = std::tan(0.5 * camera.vertical_fov_deg * std::numbers::pi / 180);
  f.aspect = double(width) / height;
  return f;
}

uint8_t EncodeSrgb(float v) {
  v = std::clamp(v, 0.0f, 1.0f);
  const float s = v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
  return static_cast<uint8_t>(std::lround(255.0f * std::clamp(s, 0.0f, 1.0f)));
}

}  // namespace

Camera CornellBoxCamera() {
  Camera c;
  c.eye = {0.278, 0.273, -0.800};
  c.target = {0.278, 0.273, 0.0};
  c.up = {0, 1, 0};
  c.vertical_fov_deg = static_cast<float>(2 * std::atan(12.5 / 35.0) * 180 / std::numbers::pi);
  return c;
}

Camera FramingCamera(const Patches& p, Vec3 from, Vec3 up) {
  Vec3 lo{std::numeric_limits<double>::max(), std::numeric_limits<double>::max(),
          std::numeric_limits<double>::max()};
  Vec3 hi = -1 * lo;
  for (std::size_t i = 0; i + 2 < p.vertex_positions.size(); i += 3) {
    const Vec3 v{p.vertex_positions[i], p.vertex_positions[i + 1], p.vertex_positions[i + 2]};
    lo = {std::min(lo.x, v.x), std::min(lo.y, v.y), std::min(lo.z, v.z)};
    hi = {std::max(hi.x, v.x), std::max(hi.y, v.y), std::max(hi.z, v.z)};
  }
  Camera c;
  c.up = up;
  if (p.vertex_positions.empty()) return c;
  const Vec3 centre = 0.5 * (lo + hi);
  const double radius = std::max(1e-6, 0.5 * Length(hi - lo));
  const double distance =
      1.1 * radius / std::tan(0.5 * c.vertical_fov_deg * std::numbers::pi / 180);
  c.eye = centre + distance * Normalize(from);
  c.target = centre;
  return c;
}

StatusOr<LinearImage> Render(const Patches& p, std::span<const float> patch_rgb,
                             std::span<const float> vertex_rgb, const Camera& camera,
                             const RenderOptions& o) {
  if (o.width <= 0 || o.height <= 0 || o.width > 16384 || o.height > 16384) {
    return InvalidArgumentError("image size " + std::to_string(o.width) + "x" +
                                std::to_string(o.height) +
                                " must be between 1 and 16384 on each side");
  }
  if (o.samples_per_axis < 1 || o.samples_per_axis > 16) {
    return InvalidArgumentError("samples per axis " + std::to_string(o.samples_per_axis) +
                                " must be in 1..16");
  }
  const auto n = static_cast<std::size_t>(p.num_patches);
  if (patch_rgb.size() != 3 * n) {
    return InvalidArgumentError("radiosity has " + std::to_string(patch_rgb.size()) +
                                " values for " + std::to_string(n) +
                                " patches (expected 3 per patch)");
  }
  if (o.smooth && vertex_rgb.size() != 3 * static_cast<std::size_t>(p.num_vertices())) {
    return InvalidArgumentError("vertex radiosity has " + std::to_string(vertex_rgb.size()) +
                                " values for " + std::to_string(p.num_vertices()) +
                                " vertices (expected 3 per vertex)");
  }
  RELIGHT_ASSIGN_OR_RETURN(const CameraFrame frame, FrameOf(camera, o.width, o.height));
  const Vec3 eye = frame.eye, forward = frame.forward, right = frame.right, up = frame.up;
  const double tan_half = frame.tan_half, aspect = frame.aspect;

  RELIGHT_ASSIGN_OR_RETURN(engine::EmbreeDevice device, engine::EmbreeDevice::Create());
  RELIGHT_ASSIGN_OR_RETURN(engine::EmbreeScene scene,
                           engine::EmbreeScene::Build(device, PatchScene(p)));
  const std::vector<TriangleRef> triangles = Triangles(p);

  LinearImage img;
  img.width = o.width;
  img.height = o.height;
  img.rgb.assign(3 * static_cast<std::size_t>(o.width) * static_cast<std::size_t>(o.height), 0.0f);
  img.hit.assign(static_cast<std::size_t>(o.width) * static_cast<std::size_t>(o.height), 0);
  img.depth.assign(img.hit.size(), std::numeric_limits<float>::infinity());

  // Radiance seen along a ray, and the distance to the patch; false if it
  // leaves the scene.
  auto trace = [&](const Vec3& dir, float* out, float* distance) {
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    float tnear = 0;
    for (int bounce = 0; bounce < 16; ++bounce) {  // skip back faces, front to back
      RTCRayHit rh{};
      rh.ray.org_x = static_cast<float>(eye.x);
      rh.ray.org_y = static_cast<float>(eye.y);
      rh.ray.org_z = static_cast<float>(eye.z);
      rh.ray.dir_x = static_cast<float>(dir.x);
      rh.ray.dir_y = static_cast<float>(dir.y);
      rh.ray.dir_z = static_cast<float>(dir.z);
      rh.ray.tnear = tnear;
      rh.ray.tfar = std::numeric_limits<float>::infinity();
      rh.ray.mask = 0xFFFFFFFFu;
      rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
      rtcIntersect1(scene.get(), &ctx, &rh);
      if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
      const TriangleRef& t = triangles[rh.hit.primID];
      const auto pi = static_cast<std::size_t>(t.patch);
      const Vec3 normal{p.normals[3 * pi], p.normals[3 * pi + 1], p.normals[3 * pi + 2]};
      if (Dot(normal, dir) >= 0) {  // the back of a patch: look through it
        tnear = std::nextafter(rh.ray.tfar, std::numeric_limits<float>::infinity()) * (1 + 1e-6f);
        continue;
      }
      const float w[3] = {1 - rh.hit.u - rh.hit.v, rh.hit.u, rh.hit.v};
      for (int c = 0; c < 3; ++c) {
        float b = 0;
        if (o.smooth) {
          for (int k = 0; k < 3; ++k) {
            const std::size_t v = p.patch_vertices[4 * pi + static_cast<std::size_t>(t.corner[k])];
            b += w[k] * vertex_rgb[3 * v + static_cast<std::size_t>(c)];
          }
        } else {
          b = patch_rgb[3 * pi + static_cast<std::size_t>(c)];
        }
        out[c] = std::max(0.0f, b) * static_cast<float>(std::numbers::inv_pi);
      }
      *distance = rh.ray.tfar;
      return true;
    }
    return false;
  };

  const int s = o.samples_per_axis;
  auto render_rows = [&](int row_begin, int row_end) {
    for (int y = row_begin; y < row_end; ++y) {
      for (int x = 0; x < o.width; ++x) {
        float acc[3] = {0, 0, 0};
        bool centre_hit = false;
        float nearest = std::numeric_limits<float>::infinity();
        for (int sy = 0; sy < s; ++sy) {
          for (int sx = 0; sx < s; ++sx) {
            const double u = (2 * (x + (sx + 0.5) / s) / o.width - 1) * tan_half * aspect;
            const double v = (1 - 2 * (y + (sy + 0.5) / s) / o.height) * tan_half;
            float l[3];
            float distance = 0;
            if (trace(Normalize(forward + u * right + v * up), l, &distance)) {
              for (int c = 0; c < 3; ++c) acc[c] += l[c];
              centre_hit = true;
              nearest = std::min(nearest, distance);
            }
          }
        }
        const std::size_t px = static_cast<std::size_t>(y) * static_cast<std::size_t>(o.width) +
                               static_cast<std::size_t>(x);
        for (int c = 0; c < 3; ++c)
          img.rgb[3 * px + static_cast<std::size_t>(c)] = acc[c] / float(s * s);
        img.hit[px] = centre_hit ? 1 : 0;
        img.depth[px] = nearest;
      }
    }
  };
  const int threads =
      std::clamp(o.threads > 0 ? o.threads : static_cast<int>(std::thread::hardware_concurrency()),
                 1, o.height);
  std::vector<std::thread> pool;
  // Interleaved bands of 8 rows balance the cost of busy and empty regions.
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&, t] {
      for (int y = 8 * t; y < o.height; y += 8 * threads) render_rows(y, std::min(o.height, y + 8));
    });
  }
  for (std::thread& th : pool) th.join();
  RELIGHT_RETURN_IF_ERROR(device.TakeError());
  return img;
}

std::optional<ProjectedPoint> Project(const Camera& camera, int width, int height, Vec3 point) {
  if (width <= 0 || height <= 0) return std::nullopt;
  StatusOr<CameraFrame> frame = FrameOf(camera, width, height);
  if (!frame.ok()) return std::nullopt;
  const Vec3 d = point - frame->eye;
  const double z = Dot(d, frame->forward);
  if (!(z > 0)) return std::nullopt;
  const double u = Dot(d, frame->right) / z, v = Dot(d, frame->up) / z;
  ProjectedPoint p;
  p.x = (u / (frame->tan_half * frame->aspect) + 1) * 0.5 * width;
  p.y = (1 - v / frame->tan_half) * 0.5 * height;
  p.distance_m = Length(d);
  return p;
}

namespace {

float ExposureForLuminances(std::vector<float> lum) {
  if (lum.empty()) return 1.0f;
  const auto k = static_cast<std::ptrdiff_t>(0.95 * static_cast<double>(lum.size() - 1));
  std::nth_element(lum.begin(), lum.begin() + k, lum.end());
  const float p95 = lum[static_cast<std::size_t>(k)];
  if (!(p95 > 0) || !std::isfinite(p95)) return 1.0f;
  return -std::log(1.0f - 0.7f) / p95;
}

}  // namespace

float AutoExposure(const LinearImage& img) {
  std::vector<float> lum;
  for (std::size_t i = 0; i < img.hit.size(); ++i) {
    if (img.hit[i] != 0) lum.push_back(Luminance(&img.rgb[3 * i]));
  }
  return ExposureForLuminances(std::move(lum));
}

float AutoExposure(std::span<const float> rgb) {
  std::vector<float> lum;
  lum.reserve(rgb.size() / 3);
  for (std::size_t i = 0; i + 2 < rgb.size(); i += 3) lum.push_back(Luminance(&rgb[i]));
  return ExposureForLuminances(std::move(lum));
}

uint8_t ToneMapChannel(float radiance, float exposure) {
  return EncodeSrgb(1.0f - std::exp(-exposure * std::max(0.0f, radiance)));
}

std::vector<uint8_t> ToneMap(const LinearImage& img, float exposure) {
  std::vector<uint8_t> out(img.rgb.size());
  for (std::size_t i = 0; i < img.rgb.size(); ++i) out[i] = ToneMapChannel(img.rgb[i], exposure);
  return out;
}

Status WritePng(const std::string& path, int width, int height, std::span<const uint8_t> rgb) {
  if (width <= 0 || height <= 0 ||
      rgb.size() != 3 * static_cast<std::size_t>(width) * static_cast<std::size_t>(height)) {
    return InvalidArgumentError("PNG " + path + ": " + std::to_string(rgb.size()) +
                                " bytes for a " + std::to_string(width) + "x" +
                                std::to_string(height) + " RGB image");
  }
  const std::string tmp = path + ".tmp";
  FILE* file = std::fopen(tmp.c_str(), "wb");
  if (file == nullptr) {
    const int err = errno;
    const std::string why = "cannot write " + path + ": " + std::strerror(err);
    return err == ENOENT ? NotFoundError(why) : UnavailableError(why);
  }
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  image.width = static_cast<png_uint_32>(width);
  image.height = static_cast<png_uint_32>(height);
  image.format = PNG_FORMAT_RGB;
  const bool written =
      png_image_write_to_stdio(&image, file, 0, rgb.data(), 3 * width, nullptr) != 0;
  const std::string why = written ? "" : image.message;
  png_image_free(&image);
  const bool closed = std::fclose(file) == 0;
  if (!written || !closed || std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string reason = why.empty() ? std::strerror(errno) : why;
    std::remove(tmp.c_str());
    return UnavailableError("cannot write " + path + ": " + reason);
  }
  return OkStatus();
}

}  // namespace relight::client
