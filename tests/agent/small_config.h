// Shared test configurations. The learning test's small agent (latent 64, mlp 128, 16 conv
// channels, 48x48 depth of the point-mass problem, 96 samples x 3 iterations, batch 64, one
// thread), shared with the agent benchmark's busy-neighbour case so both measure the same
// model; and the unit tests' tiny agent.
#pragma once

#include "agent/config.h"
#include "agent/point_mass_env.h"

namespace iwm::agent {

inline AgentConfig SmallLearningConfig(bool use_depth) {
  AgentConfig c;
  c.ApplyPreset("1M");
  c.action_dim = PointMassEnv::kActionDim;
  c.prop_dim = PointMassEnv::kPropDim;
  c.use_depth = use_depth;
  c.image_size = 48;
  c.num_channels = 16;
  c.enc_dim = 64;
  c.mlp_dim = 128;
  c.latent_dim = 64;
  c.num_q = 2;
  c.batch_size = 64;
  c.horizon = 3;
  c.num_samples = 96;
  c.num_elites = 16;
  c.num_pi_trajs = 8;
  c.iterations = 3;
  c.discount = 0.9f;
  c.seed_steps = 400;
  c.buffer_capacity = 20000;
  c.depth_min_m = 0.0f;
  c.depth_max_m = 1.0f;
  c.seed = 12;
  c.threads = 1;  // tiny matrices: one thread is faster and leaves the other core to ctest -j
  return c;
}

// The unit tests' tiny agent (2 actions, 4 proprioception values, latent 16, mlp 32, 8 conv
// channels on 40x40 depth, 32 samples x 2 iterations, batch 16, 40 seed steps, buffer of
// 500, one thread): agent_test, planner_test and the checkpoint fuzz test.
inline AgentConfig TinyAgentConfig(bool use_depth = true) {
  AgentConfig c;
  c.ApplyPreset("1M");
  c.action_dim = 2;
  c.prop_dim = 4;
  c.use_depth = use_depth;
  c.image_size = 40;
  c.num_channels = 8;
  c.enc_dim = 32;
  c.mlp_dim = 32;
  c.latent_dim = 16;
  c.batch_size = 16;
  c.num_samples = 32;
  c.num_elites = 8;
  c.num_pi_trajs = 4;
  c.iterations = 2;
  c.seed_steps = 40;
  c.buffer_capacity = 500;
  c.threads = 1;
  return c;
}

// The gradient checks' model: 40x40 depth, 4 conv channels, every width 16, SimNorm groups of
// 4, 5 proprioception values and 2 actions (finite differences stay cheap and accurate).
inline AgentConfig GradCheckConfig() {
  AgentConfig c;
  c.image_size = 40;
  c.num_channels = 4;
  c.enc_dim = 16;
  c.latent_dim = 16;
  c.mlp_dim = 16;
  c.prop_dim = 5;
  c.action_dim = 2;
  c.simnorm_dim = 4;
  return c;
}

}  // namespace iwm::agent
