// The accumulation kernels of a relight's combination (relight_plan.cc):
// out += k .* in, where a relight with 48 circuit levels reads 48 patch
// responses and, with a grid, 48 point responses. Written for AVX2 + FMA
// (8 floats a vector, fused multiply-add) and chosen at run time where the
// CPU has them (CpuHasAvx2Fma); the fallback is 4-wide SSE (the build's
// baseline, where -O2 would leave the loops scalar).
//
// Thread safety: pure functions.
#pragma once

#include <cstddef>

#include "server/engine/radiosity_system.h"

namespace relight::service {

// out[3 i + c] += k[c] * in[3 i + c] over `triples` RGB triples.
void AddScaled(float* out, const float* in, std::size_t triples, const engine::Rgb& k);

// out[3 i + c] = k[c] * in[3 i + c]: bit for bit what AddScaled gives onto
// zeros, without reading `out` (the first term of a combination).
void SetScaled(float* out, const float* in, std::size_t triples, const engine::Rgb& k);

// out[3 i + c] += k[c] * in[i] over `points` values (a white quantity given
// once per point, added to RGB triples).
void AddScaledWhite(float* out, const float* in, std::size_t points, const engine::Rgb& k);

}  // namespace relight::service
