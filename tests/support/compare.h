// Norm-wise relative error ||got - want|| / ||want|| (the absolute error when
// want is all zero; infinity when the sizes differ), in double, for
// comparing radiosity arrays in tests.
#pragma once

#include <cmath>
#include <limits>
#include <vector>

namespace relight::testing {

template <typename A, typename B>
double RelativeError(const std::vector<A>& got, const std::vector<B>& want) {
  if (got.size() != want.size()) return std::numeric_limits<double>::infinity();
  double d2 = 0, w2 = 0;
  for (std::size_t i = 0; i < want.size(); ++i) {
    const double d = double(got[i]) - double(want[i]);
    d2 += d * d;
    w2 += double(want[i]) * double(want[i]);
  }
  return w2 > 0 ? std::sqrt(d2 / w2) : std::sqrt(d2);
}

}  // namespace relight::testing
