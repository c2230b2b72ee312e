// RunningScale (tdmpc2.md 4.1): a scalar S tracking the 5-95 percentile range of Q values,
// S <- S + tau * (max(P95 - P5, 1) - S), used to normalise the policy objective.
// Plain value type; not thread-safe.
#pragma once

#include <vector>

namespace iwm::agent {

class RunningScale {
 public:
  explicit RunningScale(float tau = 0.01f) : tau_(tau) {}
  // Updates S from n values (copied and sorted into scratch; no allocation once warm):
  // Step(Range(x, n)).
  void Update(const float* x, int n) { Step(Range(x, n)); }
  // max(P95 - P5, 1) of n values; Step moves S towards a range (data-parallel copies step
  // with the mean of their ranges).
  float Range(const float* x, int n);
  void Step(float range) { value_ += tau_ * (range - value_); }
  float value() const { return value_; }
  void set_value(float v) { value_ = v; }
  // The percentile (0..100) of sorted values, linear interpolation as torch.quantile.
  static float Percentile(const std::vector<float>& sorted, float p);

 private:
  float tau_;
  float value_ = 1.0f;
  std::vector<float> scratch_;
};

}  // namespace iwm::agent
