#include "agent/point_mass_env.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace iwm::agent {

PointMassEnv::PointMassEnv(const PointMassConfig& c) : cfg_(c), rng_(c.seed, 0x9e37) {
  IWM_CHECK(c.num_envs >= 1, "point_mass: num_envs must be >= 1 (got ", c.num_envs, ")");
  IWM_CHECK(c.image_size >= 8, "point_mass: image_size must be >= 8 (got ", c.image_size, ")");
  const int n = c.num_envs, S2 = c.image_size * c.image_size;
  pos_.resize(2 * n);
  vel_.resize(2 * n);
  goal_.resize(2 * n);
  t_.resize(n);
  reached_.resize(n);
  first_.resize(n);
  done_.resize(n);
  depth_.resize(size_t(n) * S2);
  final_depth_.resize(size_t(n) * S2);
  prop_.resize(n * kPropDim);
  final_prop_.resize(n * kPropDim);
  reward_.resize(n);
  ResetAll();
}

void PointMassEnv::ResetAll() {
  for (int e = 0; e < cfg_.num_envs; ++e) Reset(e);
}

void PointMassEnv::Reset(int e) {
  const int S2 = cfg_.image_size * cfg_.image_size;
  for (;;) {
    for (int k = 0; k < 2; ++k) {
      pos_[2 * e + k] = float(rng_.Uniform(-0.8, 0.8));
      goal_[2 * e + k] = float(rng_.Uniform(-0.8, 0.8));
    }
    if (std::hypot(pos_[2 * e] - goal_[2 * e], pos_[2 * e + 1] - goal_[2 * e + 1]) > 0.5f) break;
  }
  vel_[2 * e] = vel_[2 * e + 1] = 0.0f;
  t_[e] = 0;
  reached_[e] = 0;
  first_[e] = 1;
  Render(e, depth_.data() + size_t(e) * S2);
  WriteProp(e, prop_.data() + e * kPropDim);
}

void PointMassEnv::Render(int e, float* img) const {
  const int S = cfg_.image_size;
  const float gx = goal_[2 * e], gy = goal_[2 * e + 1], px = pos_[2 * e], py = pos_[2 * e + 1];
  for (int i = 0; i < S; ++i) {
    const float y = -1.0f + (i + 0.5f) * 2.0f / S;
    for (int j = 0; j < S; ++j) {
      const float x = -1.0f + (j + 0.5f) * 2.0f / S;
      float d = cfg_.floor_m;
      if (std::hypot(x - gx, y - gy) < cfg_.goal_draw_radius) d = cfg_.goal_m;
      if (std::hypot(x - px, y - py) < cfg_.mass_draw_radius) d = std::min(d, cfg_.mass_m);
      img[i * S + j] = d;
    }
  }
}

void PointMassEnv::WriteProp(int e, float* p) const {
  p[0] = pos_[2 * e];
  p[1] = pos_[2 * e + 1];
  p[2] = vel_[2 * e];
  p[3] = vel_[2 * e + 1];
}

void PointMassEnv::Step(const float* a) {
  const int S2 = cfg_.image_size * cfg_.image_size;
  finished_ = succeeded_ = 0;
  for (int e = 0; e < cfg_.num_envs; ++e) {
    first_[e] = 0;
    for (int k = 0; k < 2; ++k) {
      const float ak = std::clamp(a[2 * e + k], -1.0f, 1.0f);
      IWM_CHECK(std::isfinite(a[2 * e + k]), "point_mass:step: action is not finite");
      vel_[2 * e + k] = cfg_.speed * ak;
      pos_[2 * e + k] = std::clamp(pos_[2 * e + k] + vel_[2 * e + k], -1.0f, 1.0f);
    }
    const float dist = std::hypot(pos_[2 * e] - goal_[2 * e], pos_[2 * e + 1] - goal_[2 * e + 1]);
    reward_[e] = -dist;
    if (dist < cfg_.success_radius) reached_[e] = 1;
    ++t_[e];
    Render(e, depth_.data() + size_t(e) * S2);
    WriteProp(e, prop_.data() + e * kPropDim);
    done_[e] = t_[e] >= cfg_.episode_steps;
    if (done_[e]) {
      std::copy_n(depth_.data() + size_t(e) * S2, S2, final_depth_.data() + size_t(e) * S2);
      std::copy_n(prop_.data() + e * kPropDim, kPropDim, final_prop_.data() + e * kPropDim);
      ++finished_;
      succeeded_ += reached_[e];
      Reset(e);
    }
  }
}

}  // namespace iwm::agent
