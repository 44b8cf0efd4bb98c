// Shared by the benchmark programs: the one median every reported timing uses.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace dlf::bench {

/// The median of `v`: the middle value, or the mean of the two middle values for an even
/// count; NaN when empty.
inline double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace dlf::bench
