#include "server/common/vec3.h"

#include <cstdio>

namespace relight {

std::string Vec3::ToString() const {
  char buf[96];
  std::snprintf(buf, sizeof(buf), "(%.9g, %.9g, %.9g)", x, y, z);
  return buf;
}

}  // namespace relight
