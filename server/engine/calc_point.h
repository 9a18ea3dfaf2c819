// A calculation point: where illuminance is evaluated (a work-plane grid
// node, a vertical-illuminance meter, ...), independent of the mesh. A value
// type; shared by point_gather.h, calc_grid.h and direct_lighting.h.
#pragma once

#include "server/common/vec3.h"

namespace relight::engine {

struct CalcPoint {
  Vec3 position_m{};
  Vec3 normal{0, 0, 1};  // unit: the side whose illuminance is wanted
};

}  // namespace relight::engine
