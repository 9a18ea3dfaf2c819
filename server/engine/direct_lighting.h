// Direct lighting: the illuminance a luminaire gives every patch of a mesh,
// straight from the luminaire, with Embree visibility (docs/lighting.md,
// "Direct lighting"):
//
//   H_i = (1/A_i) * integral over patch i of I(w) cos(theta_i) / r^2 * V dA
//
// averaged over the patch (stratified points, more where the patch is large
// against its distance), with the source spread over its luminous opening
// where the receiver is closer than DirectOptions::near_field_factor times
// the opening's size (each opening point carrying an equal share of the
// intensity), so near-field illuminance stays right. docs/lighting.md has
// the sampling rules and their measured accuracy. Every piece of the
// scene's geometry casts shadows, including modelled luminaire housings.
//
// Thread safety: the functions are pure and run their own parallel loop;
// the EmbreeScene must be committed (safe to share).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "server/common/status.h"
#include "server/common/vec3.h"
#include "server/engine/calc_point.h"
#include "server/engine/embree_scene.h"
#include "server/engine/factor_hooks.h"
#include "server/engine/mesher.h"
#include "server/engine/photometry.h"

namespace relight::engine {

// Where a luminaire is and where it points (api: relight.v1.Luminaire).
struct LuminairePose {
  Vec3 position_m{};
  Vec3 aim{0, 0, -1};   // direction of gamma = 0; normalized by FrameOf
  double spin_deg = 0;  // rotation of C0 about the aim
};

// The luminaire frame in scene coordinates: u = C0, v = C90, w = aim (see
// photometry.h). C0 is +x carried by the smallest rotation taking -z to the
// aim (the half turn about x for an aim of +z), then turned by spin_deg
// counter-clockwise seen looking along the aim, so that v = u x w.
struct LuminaireFrame {
  Vec3 u, v, w;
  // A scene direction in the luminaire frame.
  Vec3 ToLocal(Vec3 d) const { return {Dot(d, u), Dot(d, v), Dot(d, w)}; }
};
// REQUIRES: pose.aim finite and non-zero.
LuminaireFrame FrameOf(const LuminairePose& pose);

// The intensity (cd) of `photometry` placed at `pose` towards the scene
// direction `d` (unit), times the tilt factor for the pose's tilt from
// nadir.
double IntensityToward(const Photometry& photometry, const LuminairePose& pose, Vec3 d);

struct DirectOptions {
  // Spread the source over its opening where r < near_field_factor x size
  // (the "five times" rule: a point source is within about 1% of a square
  // diffuse panel beyond 5 x its side).
  double near_field_factor = 5;
  // Receiver points per patch side: k = ceil(receiver_density x diameter /
  // r), clamped to [1, max_receiver_grid] (r: the nearest the patch can be
  // to the luminaire, its centroid distance less half its diameter). The
  // midpoint rule on k x k cells is then within about 1 / (8 density^2) of
  // the patch mean where the illuminance curves most (under the source).
  double receiver_density = 4;
  int max_receiver_grid = 4;  // in [1, 16]
  // Opening points per side in the near field: n = ceil(near_field_factor x
  // size / r), clamped to [2, opening_grid], so each opening cell is itself
  // about as far as the far-field rule asks (or as close as the cap allows):
  // n = 8 keeps a 1 m diffuse panel within 0.5% at 0.2 m; n = 4 is 7% low
  // there. In [1, 32]; 1 turns the near field off.
  int opening_grid = 8;
};

struct DirectStats {
  uint64_t shadow_rays = 0;  // occlusion rays traced (receiver point, source point pairs)
  uint64_t receiver_points = 0;
  double seconds = 0;  // wall time of the call
  // Time spent inside Embree's rtcOccluded calls, summed over the threads:
  // shadow_rays / trace_seconds is Embree's own rate per core.
  double trace_seconds = 0;
  std::string ToString() const;
};

// The mean direct illuminance (lux) on the front of every patch of `mesh`
// from `photometry` at `pose`, intensities times `multiplier` (white: one
// value per patch; the caller applies colour). `scene` must hold the same
// geometry as `mesh` (EmbreeScene::BuildFromMesh) plus any occluders.
// Patches the luminaire (or its opening) lies behind get 0. hooks.progress
// sees the fraction of patches done (on the calling thread); hooks.cancel is
// polled between blocks of patches. *stats, when given, is filled on success.
// Errors: INVALID_ARGUMENT naming the field for a non-finite pose, a zero
// aim, a negative or non-finite multiplier, options out of range or a
// moved-from scene; CANCELLED when hooks.cancel fired (no result then).
StatusOr<std::vector<float>> DirectIlluminance(const EmbreeScene& scene, const Mesh& mesh,
                                               const Photometry& photometry,
                                               const LuminairePose& pose, double multiplier,
                                               const DirectOptions& options = {},
                                               const JobHooks& hooks = {},
                                               DirectStats* stats = nullptr);

// The direct illuminance (lux) at each calculation point, on the side its
// normal faces: E = I(w) cos(theta) / d^2 * V from the luminaire position,
// or, where the point is closer than near_field_factor times the opening's
// size, the mean over the opening's cells exactly as for patches (one
// receiver point: a calculation point has no area to average over, so
// receiver_density and max_receiver_grid do not apply). Ray origins are
// lifted 1e-5 of the scene's extent along the point's normal, so a point
// lying on a surface is not shadowed by it. Inputs, hooks and *stats as for
// DirectIlluminance (progress is the fraction of points done).
// Errors: those of DirectIlluminance, and INVALID_ARGUMENT naming the index
// of a point with a non-finite position or a normal that is not unit
// (within 1e-6).
StatusOr<std::vector<float>> DirectIlluminanceAtPoints(
    const EmbreeScene& scene, std::span<const CalcPoint> points, const Photometry& photometry,
    const LuminairePose& pose, double multiplier, const DirectOptions& options = {},
    const JobHooks& hooks = {}, DirectStats* stats = nullptr);

}  // namespace relight::engine
