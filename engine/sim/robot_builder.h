// BuildRobot: adds a RobotSpec to a Simbody system: revolute/continuous joints become Pin
// mobilizers (M's z on the joint axis), prismatic ones Slider mobilizers (M's x on the axis),
// fixed joints Weld mobilizers; joint limits become MobilityLinearStop forces; URDF damping a
// MobilityLinearDamper. A joint listed in `locked` is built as a Weld at that position (used
// for the kinematically closed fingers). Internal to engine/sim (includes Simbody).
// Never `using namespace SimTK` at global scope here (it breaks Eigen, native-stack.md 10.1).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "sim/robot_spec.h"
#include "sim/simbody.h"

namespace iwm::sim {

struct RobotBuildOptions {
  std::map<std::string, double> locked;  // joint name -> fixed position (rad or m)
  double stop_stiffness = 1e4;           // N·m/rad (or N/m) per joint limit
  double stop_dissipation = 1.0;         // s/rad
};

struct BuiltRobot {
  std::vector<SimTK::MobilizedBodyIndex> link_body;  // per spec link
  std::vector<SimTK::MobilizedBodyIndex> dof_body;   // per movable (unlocked) joint, tree order
  std::vector<int> dof_joint;                        // spec joint index per dof
  std::vector<double> lower, upper, effort;          // per dof (effort 0 = unlimited)
  int num_dofs() const { return static_cast<int>(dof_body.size()); }
};

SimTK::Transform ToTransform(const Pose& X);
Pose ToPose(const SimTK::Transform& X);

// Adds the robot with its root link welded to `base` at X_base_root.
BuiltRobot BuildRobot(const RobotSpec& spec, SimTK::SimbodyMatterSubsystem& matter,
                      SimTK::GeneralForceSubsystem& forces, const SimTK::MobilizedBody& base,
                      const SimTK::Transform& X_base_root, const RobotBuildOptions& options);

}  // namespace iwm::sim
