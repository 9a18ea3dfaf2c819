// RadiositySystem: the factored radiosity system of one scene, answering
// emission vectors with radiosity by back-substitution.
//
// Mathematics (docs/solver.md): per colour channel, (I - rho F) B = E is
// rewritten with D = diag(A_i / rho_i) and G = A F as (D - G) B = D E, and
// scaled to S = D^-1/2 (D - G) D^-1/2 = I - K, which is SPD with eigenvalues
// in [1 - rho_max, 1 + rho_max] when every rho_i < 1 and every row sum of G is
// at most A_i. S = L L^T is factored once; a solve is
//   B = D^-1/2 S^-1 (D^1/2 E + C E_0)
// where patches with rho_i = 0 in that channel are eliminated (B_i = E_i
// exactly) and C carries their emission into the others. Channels whose
// reflectances are identical share one factor. No sign-flip matrix is used or
// needed (a published derivation's sign flip would break symmetry).
//
// Thread safety: after Build, every const method is safe to call from many
// threads at once; the object is immutable. Move-only.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <variant>
#include <vector>

#include "server/common/status.h"
#include "server/engine/factor_hooks.h"
#include "server/engine/huge_buffer.h"
#include "server/engine/rfp_cholesky.h"
#include "server/engine/symmetric_coupling.h"

namespace relight::engine {

inline constexpr int kNumChannels = 3;  // R, G, B
using Rgb = std::array<float, kNumChannels>;

enum class Scalar { kFloat, kDouble };
std::string_view ScalarName(Scalar s);  // "float" / "double"

struct RadiosityInput {
  std::span<const double> area_m2;   // n patch areas, > 0 and finite
  std::span<const Rgb> reflectance;  // n reflectances, each channel in [0, 1)
  // G = A F, n x n, entries >= 0. May be null only when every reflectance is
  // 0 (a scene black everywhere, as the direct-only validation rooms of
  // lighting standards are): then nothing couples, B = E, and the system
  // has no factor to compute.
  const SymmetricCoupling* coupling = nullptr;
  // Called once, on Build's thread, as soon as the last channel is assembled
  // (before its factorization): G is not read after that, so its owner may
  // free it (the largest buffer of the job next to the factors). May be
  // empty. Not called when Build fails before that point.
  std::function<void()> coupling_done{};
};

struct SolverOptions {
  // Scalar type of the factor. float halves memory and solve time; its error
  // is about kappa * 1e-7 with kappa <= (1 + rho_max) / (1 - rho_max).
  Scalar scalar = Scalar::kFloat;
};

// What assembly changed, so callers (and logs) see it rather than guess.
struct AssemblyReport {
  // Rows of G whose sum exceeded A_i (a numerically non-closed row): they and
  // their columns were scaled by s_i = A_i / rowsum_i, which keeps G
  // symmetric and every row sum <= A_i, so S stays SPD by construction.
  int rows_rescaled = 0;
  double max_row_excess = 0;  // max over rows of rowsum_i / A_i - 1 (0 if none)
  int max_excess_patch = -1;  // the patch with that excess, -1 if none
  int num_factors = 0;        // distinct channel systems (1 to 3)
  std::array<int, kNumChannels> channel_factor{};  // channel -> factor index
  std::vector<int> factor_active_patches;          // per factor: patches with rho > 0
  double assembly_s = 0;
  double factor_s = 0;
  std::string ToString() const;
};

// The parts API: a RadiositySystem is, besides its patch count, scalar type
// and AssemblyReport, one ChannelSystem per distinct channel. A codec (the
// record codec, server/record/) persists a system by reading its parts
// (float_systems() / double_systems()) and rebuilds it with FromParts, which
// checks them; the engine promises nothing about their bytes beyond the
// field comments below (the RFP layout is rfp_cholesky.h's).
//
// One distinct channel's system.
template <typename T>
struct ChannelSystem {
  using Scalar = T;
  std::vector<int32_t> active;   // patches with rho > 0 in this channel, ascending
  std::vector<int32_t> passive;  // patches with rho == 0, ascending
  std::vector<T> sqrt_d;         // per active patch: sqrt(A_i / rho_i)
  // |active| x |passive|, column-major: C(a, p) = G'(a, p) / sqrt_d(a).
  HugeBuffer<T> passive_coupling;
  RfpCholesky<T> factor;  // L with S = L L^T over the active patches
};

class RadiositySystem {
 public:
  // Validates the input, assembles S for each distinct channel and factors it.
  // Errors (nothing is returned on failure):
  //   INVALID_ARGUMENT naming the patch or pair and its value: sizes that do
  //     not match, area <= 0 or non-finite, reflectance < 0, >= 1 or
  //     non-finite, a coupling entry < 0 or non-finite;
  //   FAILED_PRECONDITION when a factorization finds the system not
  //     numerically positive definite (which channel, which patch);
  //   CANCELLED when hooks.cancel fired; RESOURCE_EXHAUSTED when memory ran out.
  // hooks.progress sees the fraction of all channels' factorization done.
  static StatusOr<RadiositySystem> Build(const RadiosityInput& input,
                                         const SolverOptions& options = {},
                                         const JobHooks& hooks = {});

  // Reassembles a system from its parts (see ChannelSystem), as a codec reads
  // them back. Checks
  // that the parts are mutually consistent (factor count and channel map,
  // active/passive lists partitioning [0, num_patches), vector and matrix
  // sizes, factors factored); DATA_LOSS naming the first inconsistency if
  // not, so a damaged record can never be solved with.
  template <typename T>
  static StatusOr<RadiositySystem> FromParts(int num_patches, AssemblyReport report,
                                             std::vector<ChannelSystem<T>> systems);

  int num_patches() const { return num_patches_; }
  Scalar scalar() const { return scalar_; }
  const AssemblyReport& report() const { return report_; }

  // Radiosity for one emission. Both spans hold n RGB triples, patch-major
  // (E_0r E_0g E_0b E_1r ...), in lm/m^2 (any consistent unit). INVALID_ARGUMENT if a size is wrong
  // or an emission value is negative or non-finite (naming the patch); the
  // output is untouched then.
  Status Solve(std::span<const float> emission, std::span<float> radiosity) const;
  Status Solve(std::span<const double> emission, std::span<double> radiosity) const;

  // `count` emissions at once (count * n * 3 values each, emission k at offset
  // k * n * 3). One multi-right-hand-side solve per channel factor; results
  // equal `count` single solves to rounding.
  Status SolveBatch(int count, std::span<const float> emission, std::span<float> radiosity) const;
  Status SolveBatch(int count, std::span<const double> emission, std::span<double> radiosity) const;

  // The same multi-right-hand-side solve for emissions that have already
  // been validated, each in its own buffer: emission k is read from
  // emissions[k] and its radiosity written to radiosity[k], so a batch of
  // requests is solved without gathering them into one block or slicing the
  // result out of one (the service's request path, SolveBatcher).
  // REQUIRES: emissions.size() == radiosity.size(); every span holds
  // num_patches() * 3 values (both CHECKed); every emission value is
  // non-negative and finite (the caller's validation; not re-read here).
  // Errors: RESOURCE_EXHAUSTED when scratch memory runs out.
  Status SolveColumns(std::span<const std::span<const float>> emissions,
                      std::span<const std::span<float>> radiosity) const;

  // The illuminance each patch receives from the other patches (n x 3,
  // lux): everything but a luminaire's direct light, given the radiosity
  // `radiosity` that `emission` produced (both n x 3, patch-major, as Solve
  // takes them). For a patch that reflects in a channel it is recovered
  // from B = E + rho H as (B - E) / rho; for a black patch (rho = 0, whose B
  // says nothing about what arrives) it is gathered from the passive
  // coupling, (1 / A_p) sum_a G(a, p) B_a over the reflecting patches a.
  // Light from one black patch onto another is not included: that coupling
  // is not kept (a black emitter lighting a black receiver). `area_m2` and
  // `reflectance` are the n values the system was built from.
  // REQUIRES: every span has its n or n x 3 values (CHECKed).
  void IncidentFromPatches(std::span<const double> area_m2, std::span<const Rgb> reflectance,
                           std::span<const float> emission, std::span<const float> radiosity,
                           std::span<float> incident) const;

  // Resident bytes of factor k's Cholesky factor (the RFP array).
  std::size_t factor_bytes(int k) const;
  // The parts (see ChannelSystem): the one matching scalar() is non-null and
  // holds report().num_factors systems; the other is nullptr.
  const std::vector<ChannelSystem<float>>* float_systems() const;
  const std::vector<ChannelSystem<double>>* double_systems() const;

 private:
  template <typename T>
  friend class SystemBuilder;
  template <typename IO>
  Status SolveBatchImpl(int count, std::span<const IO> emission, std::span<IO> radiosity) const;
  template <typename IO>
  Status SolveColumnsImpl(std::span<const std::span<const IO>> emission,
                          std::span<const std::span<IO>> radiosity) const;

  int num_patches_ = 0;
  Scalar scalar_ = Scalar::kFloat;
  AssemblyReport report_;
  std::variant<std::vector<ChannelSystem<float>>, std::vector<ChannelSystem<double>>> systems_;
};

// Which channels share a factor: those whose reflectance columns are
// bit-identical. channel_factor[c] is channel c's factor; representative[k]
// is the first channel of factor k (the one its system is assembled from).
struct ChannelGrouping {
  std::array<int, kNumChannels> channel_factor{};
  std::vector<int> representative;
};
ChannelGrouping GroupChannels(std::span<const Rgb> reflectance);

// The energy balance of one emission: per channel, the power the patches
// absorb, sum_i A_i (1 - rho_i) H_i with H the incident light it produced
// (IncidentFromPatches), over the power emitted, sum_i A_i E_i. In a closed
// scene (every patch's hemisphere sees only other patches' fronts) it is 1
// when the form factors lose nothing; an open scene is below 1 by what
// escapes. NaN for a channel that emits nothing. Spans as
// IncidentFromPatches takes them (CHECKed).
std::array<double, kNumChannels> AbsorbedOverEmitted(std::span<const double> area_m2,
                                                     std::span<const Rgb> reflectance,
                                                     std::span<const float> emission,
                                                     std::span<const float> incident);

}  // namespace relight::engine
