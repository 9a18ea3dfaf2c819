// Client-side pictures of a relit scene: the patches (client::Patches) drawn
// with their radiosity, by Embree primary rays, smooth-shaded from the vertex
// map, tone-mapped and written as PNG.
//
// A diffuse surface of radiosity B (lm/m^2) has luminance L = B / pi
// (cd/m^2) in every direction; the renderer's linear image holds L per
// pixel (RGB), averaged over `samples_per_axis`^2 stratified samples. Rays
// pass through the back of a patch (radiosity is one-sided), so a closed room
// seen from outside is drawn as a cutaway. A pixel that sees nothing is 0.
//
// Tone mapping: v = 1 - exp(-exposure * L) per channel, then the sRGB
// transfer curve, 8 bits. AutoExposure picks the exposure that maps the 95th
// percentile of the lit pixels' luminance to v = 0.7, so the emitters clip and
// the room does not; reuse one exposure across images to compare them.
//
// Thread-safety: functions are reentrant; Render uses `threads` workers.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "client/client.h"
#include "server/common/status.h"
#include "server/common/vec3.h"

namespace relight::client {

struct Camera {
  Vec3 eye;  // metres, in the scene's frame
  Vec3 target;
  Vec3 up{0, 1, 0};
  float vertical_fov_deg = 40;
};

// The Cornell box's published camera (www.graphics.cornell.edu/online/box/
// data.html), in metres: eye (0.278, 0.273, -0.800), looking along +z, up +y,
// 35 mm lens on a 25 mm film: 39.3 degrees.
Camera CornellBoxCamera();

// A camera looking at the centre of the patches' bounding box from the
// direction `from` (any length; the default is the front, -z, slightly
// above), far enough away that the whole box is in view.
Camera FramingCamera(const Patches& patches, Vec3 from = {0, 0.25, -1}, Vec3 up = {0, 1, 0});

struct RenderOptions {
  int width = 512;
  int height = 512;
  int samples_per_axis = 2;  // anti-aliasing: samples_per_axis^2 rays per pixel
  bool smooth = true;        // per-vertex radiosity (false: flat per patch)
  int threads = 0;           // 0: hardware concurrency
};

struct LinearImage {
  int width = 0, height = 0;
  std::vector<float> rgb;    // radiance, width * height * 3, row 0 at the top
  std::vector<uint8_t> hit;  // 1 where any of a pixel's samples sees a patch
  // Per pixel, the distance (m) from the eye to the nearest patch front any
  // of its samples sees; infinity where none does. Overlays test against it.
  std::vector<float> depth;
};

// Where a point of the scene lands in a width x height picture from
// `camera` (the same frame Render casts its rays in): x to the right and y
// down in pixels (a pixel's centre at +0.5), and the distance from the eye.
struct ProjectedPoint {
  double x = 0, y = 0;
  double distance_m = 0;
};
// nullopt for a point at or behind the eye's plane, or a camera whose eye,
// target and up are collinear.
std::optional<ProjectedPoint> Project(const Camera& camera, int width, int height, Vec3 point);

// Draws the patches with `patch_rgb` (3 per patch, lm/m^2) or, when
// options.smooth, with `vertex_rgb` (3 per vertex of the vertex map). Errors:
// INVALID_ARGUMENT for sizes that do not match the patches or bad options.
StatusOr<LinearImage> Render(const Patches& patches, std::span<const float> patch_rgb,
                             std::span<const float> vertex_rgb, const Camera& camera,
                             const RenderOptions& options);

// The exposure that maps the 95th percentile of lit-pixel luminance to 0.7
// after tone mapping; 1 if nothing is lit.
float AutoExposure(const LinearImage& image);

// The same over any radiance triples (e.g. per-vertex colours of a PLY).
float AutoExposure(std::span<const float> radiance_rgb);

// 8-bit sRGB, width * height * 3.
std::vector<uint8_t> ToneMap(const LinearImage& image, float exposure);
// One channel: luminance (cd/m^2) to 8-bit sRGB.
uint8_t ToneMapChannel(float radiance, float exposure);

// Writes 8-bit RGB as PNG, to PATH.tmp renamed over PATH (a failure never
// leaves a truncated picture). INVALID_ARGUMENT for a size mismatch;
// NOT_FOUND (missing folder) or UNAVAILABLE naming the path for file errors.
Status WritePng(const std::string& path, int width, int height, std::span<const uint8_t> rgb);

}  // namespace relight::client
