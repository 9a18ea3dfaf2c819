// Synthetic, physically valid radiosity systems for tests and the benchmark.
//
// Patches sit at random points of a unit torus; the coupling between two
// patches falls off with distance like the view between surfaces of a room
// (a Gaussian plus a constant floor, so every patch sees every other a
// little), and is then balanced by a symmetric Sinkhorn scaling so each row
// of F sums to the requested closure (1 = a closed room). The spectrum of
// rho F is spread like a real room's (many slowly decaying modes), so the
// iterative baselines are not flattered by a clustered spectrum.
#pragma once

#include <cstdint>
#include <vector>

#include "server/engine/radiosity_system.h"
#include "server/engine/symmetric_coupling.h"

namespace relight::testing {

struct SyntheticOptions {
  int num_patches = 100;
  double rho_min = 0.0;  // per patch and channel, uniform in [rho_min, rho_max]
  double rho_max = 0.9;
  bool distinct_channels = true;  // false: one rho for all three channels
  double closure_min = 1.0;       // row sums of F, uniform in [min, max]
  double closure_max = 1.0;
  double zero_rho_fraction = 0;  // patches whose rho is 0 in every channel
  double kernel_width = 0.1;     // Gaussian width on the unit torus
  double kernel_floor = 0.02;    // constant coupling added to every pair
  uint64_t seed = 1;
};

struct SyntheticSystem {
  std::vector<double> area_m2;
  std::vector<engine::Rgb> reflectance;
  engine::SymmetricCoupling coupling;

  engine::RadiosityInput input() const { return {area_m2, reflectance, &coupling}; }
  int n() const { return coupling.n(); }
};

SyntheticSystem MakeSyntheticSystem(const SyntheticOptions& options);

// Random emission, n RGB triples, a fraction `emitter_fraction` of patches lit
// with values in [0, 10] W/m^2 (others 0).
std::vector<float> RandomEmission(int n, double emitter_fraction, uint64_t seed);

}  // namespace relight::testing
