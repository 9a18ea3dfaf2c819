// The content hash of a scene's computation: the cache key under which
// storage and the service keep a scene's coupling and factors.
//
// It covers everything that changes G or the factors, and nothing else
// (docs/scene.md lists the exact byte stream): the engine format version,
// the canonical scene (vertices, faces and surfaces in their given order,
// every number as its IEEE bytes, names length-prefixed), the meshing
// options (grade_contacts among them), and the form-factor options that
// change results (visibility_grid, refine_partial, near_points, near_ratio,
// far_ratio; not ray_api or num_threads, which give the same G bit for
// bit). A version bump makes every old entry a cache miss.
//
// Thread-safe (pure function).
#pragma once

#include <string>

#include "server/engine/form_factors.h"
#include "server/engine/mesher.h"
#include "server/engine/scene.h"

namespace relight::engine {

// Bump when the mesher, the form-factor method or the stored layout change
// results for an unchanged scene. 2: contact grading in the mesher (and
// MeshOptions::grade_contacts in the stream).
inline constexpr int kEngineFormatVersion = 2;

// XXH3-128 of the canonical byte stream, as 32 lower-case hex digits.
std::string ContentHash(const Scene& scene, const MeshOptions& mesh_options,
                        const FormFactorOptions& ff_options);

}  // namespace relight::engine
