// PointMassEnv: a tiny built-in learning problem for tests (no Simbody, no OpenGL).
// N independent 2-D point masses in the arena [-1, 1]^2, velocity-controlled: each step
// p <- clamp(p + speed * a, -1, 1), a in [-1, 1]^2. A goal is drawn per episode; it is
// visible ONLY in the depth-like image (a top-down view: floor at floor_m, the goal a
// raised disc at goal_m, the mass a smaller disc at mass_m). The proprio vector holds
// the mass position and last velocity (4 numbers), never the goal. Reward -|p - g|;
// an episode succeeds when the mass comes within success_radius of the goal.
// Deterministic given the seed; not thread-safe.
#pragma once

#include <cstdint>
#include <vector>

#include "core/rng.h"

namespace iwm::agent {

struct PointMassConfig {
  int num_envs = 8;
  int image_size = 48;
  int episode_steps = 25;
  float speed = 0.15f;
  float success_radius = 0.3f;
  float goal_draw_radius = 0.25f;  // drawn radius of the goal disc (m)
  float mass_draw_radius = 0.12f;
  float floor_m = 1.0f, goal_m = 0.6f, mass_m = 0.8f;
  uint64_t seed = 7;
};

class PointMassEnv {
 public:
  explicit PointMassEnv(const PointMassConfig& cfg);
  // Starts a new episode in every env.
  void ResetAll();
  // Steps all envs with actions (N x 2). Envs whose episode ended are reset after the
  // step: their observation is then the first of a new episode and first(e) is true.
  void Step(const float* actions);

  const PointMassConfig& cfg() const { return cfg_; }
  int num_envs() const { return cfg_.num_envs; }
  const std::vector<float>& depth() const { return depth_; }  // N x S*S (metres)
  const std::vector<float>& prop() const { return prop_; }    // N x 4
  const std::vector<float>& reward() const { return reward_; }
  const std::vector<uint8_t>& first() const { return first_; }
  // Episodes finished during the last Step, and how many of them succeeded.
  int finished() const { return finished_; }
  int succeeded() const { return succeeded_; }
  // For the obs of a finished episode before reset (what observe() records as last entry).
  const std::vector<float>& final_depth() const { return final_depth_; }
  const std::vector<float>& final_prop() const { return final_prop_; }
  const std::vector<uint8_t>& done() const { return done_; }

  static constexpr int kPropDim = 4;
  static constexpr int kActionDim = 2;

 private:
  void Reset(int e);
  void Render(int e, float* img) const;
  void WriteProp(int e, float* p) const;

  PointMassConfig cfg_;
  Rng rng_;
  std::vector<float> pos_, vel_, goal_;
  std::vector<int> t_;
  std::vector<uint8_t> reached_, first_, done_;
  std::vector<float> depth_, prop_, reward_, final_depth_, final_prop_;
  int finished_ = 0, succeeded_ = 0;
};

}  // namespace iwm::agent
