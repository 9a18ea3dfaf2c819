// RelightPlan: one relight request, decoded and validated once, at the edge.
//
// The Relight stream and the unary Solve answer a request the same way
// (RelightService::HandleRelight): PlanRelight checks everything the request
// says against its scene (emission sizes, patch indices, signs and
// finiteness, group and surface names, the output subset), and nothing below
// checks it again: SolveBatcher and RadiositySystem::SolveColumns state these
// as preconditions and CHECK the sizes.
//
// Copies of the emission: a dense emission is read where the request holds
// it and the scene's own emission where the scene holds it; only sparse
// emission and surface overrides build an n x 3 vector, the one copy between
// the decoded message and the solver. The radiosity is written straight into
// the response's buffer (RadiosityOutput) unless the request asks for a patch
// subset, which is taken from a scratch buffer afterwards.
//
// Luminaires: a request that turns luminaires on (group scales naming their
// circuits, per-luminaire levels, or the scene's own emission) adds each
// luminaire's unit response times its level on either path, and the
// incident illuminance (RelightRequest.incident) is combined the same way.
//
// Calculation objects (RelightRequest.calculations): on the group path their
// illuminance is combined from the objects' group and luminaire point
// responses like the radiosity; on the solve path the solved radiosity and
// the emission are gathered through the object's factors (one GEMM) and the
// luminaires' point responses added (served_calculations.h).
//
// Lifetime: a plan points into its request, its scene and its layout; all
// must outlive it. A plan is a value; moving it keeps those views valid.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"
#include "server/engine/radiosity_system.h"
#include "server/service/served_calculations.h"
#include "server/service/served_layout.h"
#include "server/service/served_scene.h"

namespace relight::service {

struct RelightPlan {
  enum class Path {
    kGroupResponses,   // B = sum_g scale_g * R_g from the stored group responses
    kTriangularSolve,  // a solve of `emission` on the scene's factor
  };
  Path path = Path::kTriangularSolve;
  // kGroupResponses: one scale per group of the scene, each channel >= 0.
  std::vector<engine::Rgb> group_scales;
  // kTriangularSolve: n x 3 values, each >= 0 and finite; a view of the
  // request, of the scene, or of built_emission.
  std::span<const float> emission;
  std::vector<float> built_emission;
  // Patch indices to answer, each < n; empty: every patch. A view of the
  // request.
  std::span<const uint32_t> patch_subset;
  bool float_le_bytes = false;  // radiosity_le rather than repeated radiosity
  bool per_vertex = false;      // also vertex_radiosity
  bool incident = false;        // also the incident illuminance
  // The luminaire layout answered with (nullptr: the scene has none).
  const ServedLayout* layout = nullptr;
  // Empty when no luminaire is on; else one per luminaire of `layout`: the
  // per-channel factor of its unit response (level x multiplier x colour).
  std::vector<engine::Rgb> luminaire_scales;
  // The calculation objects to answer, in the request's order (views of the
  // calculations the request was planned with, made for `layout`).
  std::vector<const ServedCalcObject*> calculations;
  bool calculations_rgb = false;  // also their RGB, not only Y
};

// Plans `request` for `scene` with its luminaire `layout` and calculation
// objects `calcs` (nullptr: none; REQUIRES: made for `layout`, CHECKed).
// Errors name the element: INVALID_ARGUMENT for wrong lengths, patch indices
// out of range (emission or patch_subset), negative or non-finite values, no
// emission at all; NOT_FOUND for an unknown group, circuit, luminaire,
// surface or calculation object name.
StatusOr<RelightPlan> PlanRelight(const ServedScene& scene, const ServedLayout* layout,
                                  const v1::RelightRequest& request,
                                  const ServedCalculations* calcs = nullptr);

// Where the radiosity of all n patches (n x 3, patch-major) is to be written:
// the response's own radiosity buffer (sized here) when the plan has no patch
// subset, else `scratch` (resized here).
std::span<float> RadiosityOutput(const RelightPlan& plan, const ServedScene& scene,
                                 v1::RelightResponse* response, std::vector<float>* scratch);

// Writes B = sum_g scale_g * R_g + sum_l scale_l * R_l (groups, luminaires)
// into `radiosity` (n x 3).
// REQUIRES: plan.path == kGroupResponses, and the scene has a response for
// every group (CHECKed).
void CombineGroupResponses(const RelightPlan& plan, const ServedScene& scene,
                           std::span<float> radiosity);

// Completes the response once `radiosity` (what RadiosityOutput returned)
// holds the answer of the plan's path (on kTriangularSolve: the solve of
// plan.emission alone, to which the luminaires are added here): incident
// illuminance, the calculation objects, the patch subset, per-vertex values,
// num_patches, layout_version. Errors: INVALID_ARGUMENT when a calculation
// object's illuminance overflows to infinity (emission near FLT_MAX).
Status FinishRadiosity(const RelightPlan& plan, const ServedScene& scene,
                       std::span<float> radiosity, v1::RelightResponse* response);

}  // namespace relight::service
