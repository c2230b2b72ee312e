#include "agent/running_scale.h"

#include <algorithm>
#include <cmath>

namespace iwm::agent {

float RunningScale::Percentile(const std::vector<float>& x, float p) {
  const int n = static_cast<int>(x.size());
  const float pos = p * static_cast<float>(n - 1) / 100.0f;
  const int lo = static_cast<int>(std::floor(pos));
  const int hi = std::min(lo + 1, n - 1);
  const float w = pos - static_cast<float>(lo);
  return (1.0f - w) * x[lo] + w * x[hi];
}

float RunningScale::Range(const float* x, int n) {
  scratch_.assign(x, x + n);
  std::sort(scratch_.begin(), scratch_.end());
  return std::max(Percentile(scratch_, 95.0f) - Percentile(scratch_, 5.0f), 1.0f);
}

}  // namespace iwm::agent
