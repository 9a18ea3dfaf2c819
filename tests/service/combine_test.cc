// The combination kernels (server/service/combine.h): SetScaled is AddScaled
// onto zeros, bit for bit, on every length (vector body and scalar tail) and
// on signed zeros, so a group relight's answer does not depend on which one
// wrote its first term. The CTest service_combine_baseline_cpu runs the same
// on the SSE kernels.
#include "server/service/combine.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <vector>

namespace relight::service {
namespace {

TEST(CombineTest, SetScaledIsAddScaledOntoZerosBitForBit) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> value(-2.0f, 50.0f);
  const engine::Rgb k{0.3f, 1.7f, 0.0f};
  for (std::size_t triples : {0, 1, 2, 3, 7, 8, 9, 17, 24, 41, 7989}) {
    std::vector<float> in(3 * triples);
    for (float& v : in) v = value(rng);
    if (!in.empty()) in[0] = -0.0f;  // k * -0 is -0; onto +0 it is +0
    std::vector<float> added(in.size(), 0.0f), set(in.size(), std::nanf(""));
    AddScaled(added.data(), in.data(), triples, k);
    SetScaled(set.data(), in.data(), triples, k);
    // (memcmp only on non-empty arrays: an empty vector's data() may be null.)
    EXPECT_TRUE(in.empty() || std::memcmp(added.data(), set.data(), in.size() * sizeof(float)) == 0)
        << triples << " triples";
  }
}

}  // namespace
}  // namespace relight::service
