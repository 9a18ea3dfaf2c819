// Direct lighting: the illuminance a luminaire gives every patch of a mesh,
// straight from the luminaire, with Embree visibility (docs/solver.md,
// "Luminaires"):
//
//   H_i = (1/A_i) * integral over patch i of I(w) cos(theta_i) / r^2 * V dA
//
// averaged over the patch (stratified points, more where the patch is large
// against its distance), with the source spread over its luminous opening
// where the receiver is closer than DirectOptions::near_field_factor times
// the opening's size (each opening point carrying an equal share of the
// intensity), so near-field illuminance stays right. Every piece of the
// scene's geometry casts shadows, including modelled luminaire housings.
//
// Thread safety: the functions are pure and run their own parallel loop;
// the EmbreeScene must be committed (safe to share).
#pragma once

#include <cstdint>
#include <vector>

#include "server/common/status.h"
#include "server/common/vec3.h"
#include "server/engine/embree_scene.h"
#include "server/engine/factor_hooks.h"
#include "server/engine/mesher.h"
#include "server/engine/photometry.h"

namespace relight::engine {

// Where a luminaire is and where it points (api: relight.v1.Luminaire).
struct LuminairePose {
  Vec3 position_m;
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
  // Spread the source over its opening where r < near_field_factor x size.
  double near_field_factor = 5;
  // Receiver points per patch side: 1 when the patch is small against its
  // distance to the luminaire, up to this many where it is not.
  int max_receiver_grid = 4;
  // Opening points per side in the near field.
  int opening_grid = 4;
};

struct DirectStats {
  uint64_t shadow_rays = 0;  // occlusion rays traced (receiver point, source point pairs)
  double seconds = 0;
};

// The mean direct illuminance (lux) on the front of every patch of `mesh`
// from `photometry` at `pose`, intensities times `multiplier` (white: one
// value per patch; the caller applies colour). `scene` must hold the same
// geometry as `mesh` (EmbreeScene::BuildFromMesh) plus any occluders.
// Errors: INVALID_ARGUMENT for a non-finite pose or a zero aim or a
// negative multiplier; CANCELLED when hooks.cancel fired.
StatusOr<std::vector<float>> DirectIlluminance(const EmbreeScene& scene, const Mesh& mesh,
                                               const Photometry& photometry,
                                               const LuminairePose& pose, double multiplier,
                                               const DirectOptions& options = {},
                                               const JobHooks& hooks = {},
                                               DirectStats* stats = nullptr);

}  // namespace relight::engine
