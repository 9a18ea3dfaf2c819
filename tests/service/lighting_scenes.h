// Scenes and luminaires the lighting tests build (closed rooms, isotropic
// and cosine sources) and the two calls every one of them starts with
// (tests/service/lighting_test.cc, calculations_test.cc; the benchmark's rooms are its own).
#pragma once

#include <string>
#include <vector>

#include "client/client.h"
#include "relight/v1/relight.pb.h"
#include "server/common/status.h"
#include "server/common/vec3.h"

namespace relight::testing {

// A surface of grey reflectance rho and grey emission (lm/m^2).
v1::Surface Surf(const std::string& name, float rho, float emission = 0,
                 const std::string& group = "");

// A closed room [0, w] x [0, d] x [0, h], z up, every face facing inward:
// floor, ceiling, and four walls, with the given surfaces (6 entries, in
// that order: floor, ceiling, y = 0, y = d, x = 0, x = w).
client::SceneData Room(double w, double d, double h, std::vector<v1::Surface> surfaces);

// A cube of side `size` whose six faces all have reflectance rho.
client::SceneData UniformRoom(double size, float rho);

// An isotropic point source of `lumens` at p.
v1::Luminaire Isotropic(const std::string& name, double lumens, Vec3 p,
                        const std::string& circuit = "");

// A cosine (Lambertian) downlight of normal intensity i0 cd, as an IES
// LM-63-2002 file: I(gamma) = i0 cos(gamma) up to 90 degrees, rotationally
// symmetric, tabulated every 5 degrees.
std::string LambertianIes(double i0);

// Uploads `scene` (meshed to max_edge metres) through `c` and waits until it
// is READY, failing the current test otherwise; returns its id.
std::string UploadReady(client::Client& c, const client::SceneData& scene, double max_edge,
                        const std::string& name);

// Replaces the layout of scene `id` with `luminaires` (replace) or upserts
// them.
StatusOr<v1::LayoutStatus> SetLayout(client::Client& c, const std::string& id,
                                     std::vector<v1::Luminaire> luminaires, bool replace = true);

}  // namespace relight::testing
