// The pieces of RadiositySystem's assembly (docs/solver.md, "Assembly") that
// a caller holding only part of G needs too: the single-process
// RadiositySystem::Build and the distributed backend (server/mpi/, each rank
// a set of blocks of G) both assemble S and C through these functions, so
// the two cannot drift apart. What is shared:
//   - the per-patch checks (area, reflectance) and the per-entry check of G;
//   - the symmetric rescale s_i = min(1, A_i / rowsum_i) from the row sums
//     (a distributed caller sums its own entries and reduces across ranks);
//   - (the channels that share a factor: GroupChannels, radiosity_system.h);
//   - one channel's active/passive partition and its D^1/2 scaling;
//   - the per-entry formulas of S = I - K and of C.
// The loops over entries stay with each caller (packed rows in one process,
// block-cyclic local arrays on a rank).
//
// Thread safety: free functions without shared state.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include "server/common/status.h"
#include "server/engine/radiosity_system.h"

namespace relight::engine {

// "red", "green", "blue".
const char* ChannelName(int c);

// Every area positive and finite, every reflectance in [0, 1) per channel
// (the closed system is singular at rho = 1; NaN fails), sizes equal.
// INVALID_ARGUMENT naming the patch and the value otherwise.
Status ValidatePatchInputs(std::span<const double> area_m2, std::span<const Rgb> reflectance);

// A coupling entry must be non-negative and finite; INVALID_ARGUMENT naming
// the pair otherwise.
inline bool CouplingEntryValid(float g) { return g >= 0.0f && std::isfinite(g); }
Status InvalidCouplingEntry(int i, int j, float g);

// The symmetric rescale: s_i = A_i / rowsum_i for every row whose sum
// exceeds A_i, else 1. Counts the rescaled rows and the largest excess in
// `report` (rows_rescaled, max_row_excess, max_excess_patch).
// REQUIRES: row_sum.size() == area_m2.size().
std::vector<double> RescaleFromRowSums(std::span<const double> area_m2,
                                       std::span<const double> row_sum, AssemblyReport& report);

// One channel's split into active (rho > 0) and passive (rho = 0) patches.
struct ChannelPartition {
  std::vector<int32_t> active;      // ascending
  std::vector<int32_t> passive;     // ascending
  std::vector<int32_t> active_of;   // per patch: index into active, or -1
  std::vector<int32_t> passive_of;  // per patch: index into passive, or -1
  std::vector<double> sqrt_d;       // per active patch: sqrt(A_i / rho_i)
  std::vector<double> inv_sqrt_d;   // per patch: 1 / sqrt_d, 0 for passive ones
};
ChannelPartition PartitionChannel(std::span<const double> area_m2, std::span<const Rgb> reflectance,
                                  int channel);

// G'(i, j) = s_i s_j G(i, j), the rescaled coupling.
inline double RescaledCoupling(float g, double s_i, double s_j) { return s_i * s_j * g; }
// S(i, j) for two active patches: 1 - K_ii on the diagonal, -K_ij off it,
// K_ij = G'(i, j) / (sqrt_d_i sqrt_d_j). w: inv_sqrt_d.
inline double SystemEntry(bool diagonal, double g_rescaled, double w_i, double w_j) {
  const double k = g_rescaled * w_i * w_j;
  return diagonal ? 1.0 - k : -k;
}
// C(a, p) = G'(a, p) / sqrt_d_a for active a, passive p. w_a: inv_sqrt_d.
inline double PassiveCouplingEntry(double g_rescaled, double w_a) { return g_rescaled * w_a; }

}  // namespace relight::engine
