#include "server/engine/system_assembly.h"

#include <limits>
#include <sstream>
#include <string>

#include "server/common/check.h"

namespace relight::engine {
namespace {

constexpr const char* kChannelNames[kNumChannels] = {"red", "green", "blue"};

std::string Num(double v) {
  std::ostringstream out;
  out.precision(9);
  out << v;
  return out.str();
}

}  // namespace

const char* ChannelName(int c) { return kChannelNames[c]; }

Status ValidatePatchInputs(std::span<const double> area_m2, std::span<const Rgb> reflectance) {
  const std::size_t n = area_m2.size();
  if (n > static_cast<std::size_t>(std::numeric_limits<int>::max() / 2)) {
    return InvalidArgumentError("too many patches: " + std::to_string(n));
  }
  if (reflectance.size() != n) {
    return InvalidArgumentError("reflectance has " + std::to_string(reflectance.size()) +
                                " patches, area has " + std::to_string(n));
  }
  for (std::size_t i = 0; i < n; ++i) {
    const double a = area_m2[i];
    if (!(a > 0) || !std::isfinite(a)) {
      return InvalidArgumentError("patch " + std::to_string(i) + ": area_m2 = " + Num(a) +
                                  " must be positive and finite");
    }
    for (int c = 0; c < kNumChannels; ++c) {
      const float rho = reflectance[i][static_cast<std::size_t>(c)];
      // The closed system is singular at rho = 1; NaN fails both comparisons.
      if (!(rho >= 0.0f && rho < 1.0f)) {
        return InvalidArgumentError("patch " + std::to_string(i) + ": reflectance " +
                                    kChannelNames[c] + " = " + Num(rho) + " is not in [0, 1)");
      }
    }
  }
  return OkStatus();
}

Status InvalidCouplingEntry(int i, int j, float g) {
  return InvalidArgumentError("coupling G(" + std::to_string(i) + ", " + std::to_string(j) +
                              ") = " + Num(g) + " must be non-negative and finite");
}

std::vector<double> RescaleFromRowSums(std::span<const double> area_m2,
                                       std::span<const double> row_sum, AssemblyReport& report) {
  CHECK_EQ(row_sum.size(), area_m2.size());
  const std::size_t n = area_m2.size();
  std::vector<double> scale(n, 1.0);
  for (std::size_t i = 0; i < n; ++i) {
    const double a = area_m2[i];
    const double sum = row_sum[i];
    if (sum > a) {
      scale[i] = a / sum;
      ++report.rows_rescaled;
      const double excess = sum / a - 1.0;
      if (excess > report.max_row_excess) {
        report.max_row_excess = excess;
        report.max_excess_patch = static_cast<int>(i);
      }
    }
  }
  return scale;
}

ChannelPartition PartitionChannel(std::span<const double> area_m2, std::span<const Rgb> reflectance,
                                  int channel) {
  const std::size_t n = area_m2.size();
  CHECK_EQ(reflectance.size(), n);
  ChannelPartition p;
  p.active_of.assign(n, -1);
  p.passive_of.assign(n, -1);
  p.inv_sqrt_d.assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const double rho = reflectance[i][static_cast<std::size_t>(channel)];
    if (rho > 0) {
      p.active_of[i] = static_cast<int32_t>(p.active.size());
      p.active.push_back(static_cast<int32_t>(i));
      const double sqrt_d = std::sqrt(area_m2[i] / rho);
      p.sqrt_d.push_back(sqrt_d);
      p.inv_sqrt_d[i] = 1.0 / sqrt_d;
    } else {
      p.passive_of[i] = static_cast<int32_t>(p.passive.size());
      p.passive.push_back(static_cast<int32_t>(i));
    }
  }
  return p;
}

}  // namespace relight::engine
