// GenerateDemos: AutoMate's disassembly demonstrations, in the simulator (AM-IGE
// automate_task_disassemble): the plug starts inserted and grasped; the fingertip target is
// lifted by demo_lift_factor x disassembly distance (demo_lift_time), and if the plug rose
// clear of the socket the fingertip is driven to a random nearby pose (grasp position + 5 cm z
// +- demo_random_pos, hand down +- demo_random_rot per Euler angle, demo_random_time), logging
// the fingertip position every control step. Attempts run in parallel on the thread pool;
// attempt i uses Rng(seed).Split(i) and successes are kept in attempt order, so the result does
// not depend on the thread count. Main thread (it shows progress).
#pragma once

#include <cstdint>
#include <memory>

#include "sim/demos.h"
#include "sim/geometry.h"
#include "sim/robot_spec.h"
#include "sim/scene_config.h"

namespace iwm::sim {

struct DemoOptions {
  int count = 100;
  int max_attempts = 0;  // 0: 3 x count
  uint64_t seed = 1;
  bool progress = true;
};

std::shared_ptr<DemoSet> GenerateDemos(std::shared_ptr<const SceneConfig> cfg,
                                       std::shared_ptr<const RobotSpec> robot,
                                       std::shared_ptr<const ContactAssembly> assembly,
                                       const DemoOptions& options);

}  // namespace iwm::sim
