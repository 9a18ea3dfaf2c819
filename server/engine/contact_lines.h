// Contact lines: where a face of a scene touches or nearly touches another
// face, such as a block's foot on a floor, a table top against a wall or a
// panel just under a ceiling. The mesher grades patches toward them
// (mesher.h), because there the radiosity changes on a scale far below the
// patch size (a contact shadow), and one patch would average lit and covered
// floor.
//
// A contact is an edge of a face A whose two ends lie within `max_gap_m` of
// the plane of another face B, clipped to B's polygon (projected onto B's
// plane). It gives up to two lines:
// - on B, the clipped segment, unless it runs along one of B's own edges
//   (two walls meeting in a room corner, or coplanar neighbours, are not
//   contacts) or A lies behind B; B's patches are refined around it;
// - on A, the same stretch of A's edge, when B reaches in front of A (a
//   floor in front of a block's side face; not a ceiling behind the back of
//   a panel facing down); A's patches are graded toward that edge.
// Geometric only (planes, edges, convex polygons): no rays, no Embree.
//
// Thread-safety: a pure function.
#pragma once

#include <cstdint>
#include <vector>

#include "server/common/vec3.h"
#include "server/engine/scene.h"

namespace relight::engine {

struct ContactLine {
  int32_t face = 0;  // the face whose patches are refined toward the line
  // The segment, in `face`'s plane (within rounding).
  Vec3 a_m, b_m;
  // The face's own edge (k: corners k -> k + 1) that the line runs along,
  // or -1 when the line crosses the face's interior.
  int32_t edge = -1;
  // Only the side of the line in front of this plane (unit normal n, points
  // x with Dot(n, x) > offset) needs refining: the other side is covered by
  // the touching face's solid (a block's footprint). has_side false: both
  // sides (a panel parallel to the face covers one side only if it is
  // larger than the line's neighbourhood; both are refined).
  bool has_side = false;
  Vec3 side_normal;
  double side_offset = 0;
};

// REQUIRES: ValidateScene(scene) is OK; max_gap_m >= 0.
// Returns every contact line of the scene, grouped by face in ascending face
// order, each face's lines in a fixed order (the same scene always gives the
// same lines bit for bit). Cost: a sweep over the faces' bounding boxes,
// then a few dozen operations per pair of faces whose boxes (grown by
// max_gap_m) overlap.
std::vector<ContactLine> FindContactLines(const Scene& scene, double max_gap_m);

}  // namespace relight::engine
