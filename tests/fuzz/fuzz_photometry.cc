// relight_fuzz_photometry: the photometric file parsers. The whole input is
// given to Photometry::ParseIes and to Photometry::ParseEulumdat (a layout
// upload carries either as text from the client). Invariants: no crash or
// sanitizer report; an error is INVALID_ARGUMENT with a message; an accepted
// file has a finite, non-negative flux and maximum and finite, non-negative
// intensities and tilt factors in every direction tried.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "server/engine/photometry.h"

namespace relight::fuzz {
namespace {

// Not fuzz_support's Fail: that library brings in the whole service, and
// these parsers need only the engine.
[[noreturn]] void Fail(const std::string& what) {
  std::fprintf(stderr, "fuzz invariant violated: %s\n", what.c_str());
  std::abort();
}

bool Valid(double v) { return std::isfinite(v) && v >= 0; }

void Check(const StatusOr<engine::Photometry>& p, const char* where) {
  if (!p.ok()) {
    if (p.status().code() != StatusCode::kInvalidArgument) {
      Fail(std::string(where) + " returned an unexpected code: " + p.status().ToString());
    }
    if (p.status().message().empty()) Fail(std::string(where) + " returned no message");
    return;
  }
  // The flux is a sum of non-negative terms; rounding may leave a hair below
  // zero for an all-zero-but-one table, never more.
  if (!std::isfinite(p->flux_lm()) || p->flux_lm() < -1e-9 * (1 + p->max_intensity_cd())) {
    Fail(std::string(where) + ": flux " + std::to_string(p->flux_lm()));
  }
  if (!Valid(p->max_intensity_cd())) Fail(std::string(where) + ": bad max intensity");
  const Vec3 directions[] = {{0, 0, 1},         {0, 0, -1},          {1, 0, 0},     {0, 1, 0},
                             {-1, 0, 0},        {0, -1, 0},          {0.6, 0, 0.8}, {0, 0.6, -0.8},
                             {0.48, 0.6, 0.64}, {-0.48, -0.6, -0.64}};
  for (const Vec3& d : directions) {
    if (!Valid(p->Intensity(d))) Fail(std::string(where) + ": bad intensity");
  }
  for (double a : {-400.0, -90.0, -1.0, 0.0, 22.5, 90.0, 179.0, 359.9, 720.0}) {
    for (double b : {-90.0, 0.0, 45.0, 90.0, 180.0}) {
      if (!Valid(p->IntensityAt(a, b))) Fail(std::string(where) + ": bad IntensityAt");
    }
  }
  for (double t : {-10.0, 0.0, 30.0, 90.0, 200.0}) {
    if (!Valid(p->TiltFactor(t))) Fail(std::string(where) + ": bad tilt factor");
  }
}

void Run(std::string_view input) {
  Check(engine::Photometry::ParseIes(input, "fuzz.ies"), "ParseIes");
  Check(engine::Photometry::ParseEulumdat(input, "fuzz.ldt"), "ParseEulumdat");
}

}  // namespace
}  // namespace relight::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  relight::fuzz::Run(std::string_view(reinterpret_cast<const char*>(data), size));
  return 0;
}
