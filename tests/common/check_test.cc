#include "server/common/check.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "server/common/status.h"

namespace relight {
namespace {

TEST(CheckTest, PassingChecksEvaluateOperandsOnce) {
  int calls = 0;
  auto next = [&] { return ++calls; };
  CHECK(next() == 1);
  CHECK_EQ(next(), 2);
  CHECK_NE(next(), 0);
  CHECK_LT(next(), 5);
  CHECK_LE(next(), 5);
  CHECK_GT(next(), 5);
  CHECK_GE(next(), 7);
  EXPECT_EQ(calls, 7);
}

TEST(CheckDeathTest, FailurePrintsConditionAndBothValues) {
  const std::vector<float> emission(12);
  const std::size_t stride = 24000;
  EXPECT_DEATH(CHECK_EQ(emission.size(), stride),
               "CHECK failed at .*check_test.cc:[0-9]+: emission.size\\(\\) == stride "
               "\\(12 vs 24000\\)");
  EXPECT_DEATH(CHECK_LT(3.5, 2), "3.5 < 2 \\(3.5 vs 2\\)");
  EXPECT_DEATH(CHECK(stride == 0), "CHECK failed at .*: stride == 0\n");
}

TEST(CheckDeathTest, ValuesWithToStringUseIt) {
  const Status a = InvalidArgumentError("patch 3");
  EXPECT_DEATH(CHECK_EQ(a, OkStatus()), "\\(INVALID_ARGUMENT: patch 3 vs OK\\)");
}

}  // namespace
}  // namespace relight
