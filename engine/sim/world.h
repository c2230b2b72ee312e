// World: the Simbody system of one insertion env: the robot from its URDF (fingers locked at
// the plug's width), the plug as a free body held by a 6-DoF bushing at the grasp pose, the
// socket (through the contact force's pose), the table half-space, gravity on the plug only
// (the robot is gravity compensated), the SDF contact force, the impedance controller and the
// integrator. Internal to engine/sim. Threading: one World per env, one thread at a time.
// Frames: G ground = robot base; E fingertip frame; H hand; P plug; S socket.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>

#include "sim/geometry.h"
#include "sim/robot_builder.h"
#include "sim/scene_config.h"
#include "sim/sim_forces.h"
#include "sim/simbody.h"

namespace iwm::sim {

using Vector7d = Eigen::Matrix<double, 7, 1>;

class World {
 public:
  World(const SceneConfig& cfg, std::shared_ptr<const RobotSpec> robot,
        std::shared_ptr<const ContactAssembly> assembly);
  ~World();

  // --- placing (write the state directly, then Commit() restarts the integrator)
  // Starts a placement from the pristine default state (so a placement never depends on what
  // ran before; bit-for-bit determinism whatever env ran which episode).
  void BeginPlacement();
  void SetArmQ(const Vector7d& q);
  void SetPlugPose(const Pose& X_GP);
  void SetSocketPose(const Pose& X_GS) { contact_->SetSocketPose(X_GS); }
  void ZeroVelocities();
  void Commit();  // (re)initialises the integrator from the working state
  // DLS inverse kinematics on the arm so the fingertip frame reaches X_GE; starts from the
  // current arm q; returns the final pose error (position m + rotation rad).
  double SolveIk(const Pose& X_GE);

  // --- running
  void SetTarget(const Pose& X_GE) { ctrl_->SetTarget(X_GE); }
  void SetGains(const ImpedanceGains& g) { ctrl_->SetGains(g); }
  const ImpedanceGains& gains() const { return ctrl_->gains(); }
  // Integrates dt seconds of simulated time. Throws iwm::Error if the integrator fails.
  void Advance(double dt);

  // --- reading (from the integrator's current state once running)
  Vector7d ArmQ() const;
  Vector7d ArmU() const;
  Pose FingertipPose() const;
  Eigen::Matrix<double, 6, 1> FingertipVelocity() const;  // (w, v) in G
  Pose PlugPose() const;
  Eigen::Matrix<double, 6, 1> PlugVelocity() const;  // (w, v) of the plug origin
  Pose HandPose() const;
  Pose LinkPose(int link) const;  // any robot link (for rendering)
  const Pose& socket_pose() const { return contact_->socket_pose(); }
  const Pose& X_HE() const { return X_HE_; }  // fingertip frame in the hand frame
  double time() const;
  bool StateFinite() const;
  void PointsInSocket(const Pose& X_GP, Points3* out) const { contact_->PointsInSocket(X_GP, out); }
  const ContactAssembly& assembly() const { return *asm_; }
  const RobotSpec& robot() const { return *robot_; }
  long integrator_steps() const;
  // Control steps (Advance calls) so far in which CPodes reached its internal step limit
  // (mxstep) in an interval that needs far fewer steps: a stiff contact, which CPodes only
  // prints ("[CPODES ERROR] mxstep steps taken"); see SceneConfig::step_limit_diverges.
  long step_limit_hits() const { return step_limit_hits_; }
  int contact_evaluations() const { return contact_->num_evaluations(); }

 private:
  const SimTK::State& Current() const;
  const SceneConfig& cfg_;
  std::shared_ptr<const RobotSpec> robot_;
  std::shared_ptr<const ContactAssembly> asm_;
  SimTK::MultibodySystem system_;
  SimTK::SimbodyMatterSubsystem matter_;
  SimTK::GeneralForceSubsystem forces_;
  BuiltRobot built_;
  SimTK::MobilizedBodyIndex plug_, ee_, hand_;
  SimTK::Force::LinearBushing bushing_;
  SdfContactForce* contact_ = nullptr;  // owned by the force subsystem
  ImpedanceForce* ctrl_ = nullptr;      // owned by the force subsystem
  mutable SimTK::State work_;           // state being placed before Commit()
  SimTK::State default_;
  std::unique_ptr<SimTK::Integrator> integ_;
  bool running_ = false;
  long step_limit_hits_ = 0;
  Pose X_HE_;
};

}  // namespace iwm::sim
