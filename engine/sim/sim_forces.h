// The two custom Simbody forces of the insertion scene (internal to engine/sim):
// - SdfContactForce: every plug sample point against the socket SDF and the table half-space,
//   in one batched pass per evaluation: Hunt-Crossley normal force fn = k d (1 - c vn)+ from the
//   depth d and the normal velocity vn, regularised Coulomb friction -mu fn vt / max(|vt|, eps);
//   plus the plug's velocity damping. Buffers are sized once; calcForce does not allocate.
// - ImpedanceForce: AutoMate's task-space impedance law tau = J^T (Kp e - Kd v) at the fingertip
//   frame, evaluated continuously (at every force evaluation) towards a target that the env
//   sets once per control step; per-joint torque limits; optional null-space posture term;
//   optional feed-forward of the held plug's weight.
// Threading: one instance per env, used by that env's integrator only.
// Frames: G ground (= robot base), P plug, S socket, E fingertip frame. SpatialVec = (moment, force).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "core/pose.h"
#include "sim/geometry.h"
#include "sim/scene_config.h"
#include "sim/simbody.h"

namespace iwm::sim {

class SdfContactForce : public SimTK::Force::Custom::Implementation {
 public:
  SdfContactForce(const SceneConfig& cfg, const SimTK::SimbodyMatterSubsystem& matter,
                  std::shared_ptr<const ContactAssembly> assembly, SimTK::MobilizedBodyIndex plug);
  void SetSocketPose(const Pose& X_GS);
  const Pose& socket_pose() const { return X_GS_; }

  void calcForce(const SimTK::State& s, SimTK::Vector_<SimTK::SpatialVec>& body_forces,
                 SimTK::Vector_<SimTK::Vec3>& particle_forces,
                 SimTK::Vector& mobility_forces) const override;
  SimTK::Real calcPotentialEnergy(const SimTK::State&) const override { return 0; }

  // Socket-frame coordinates of the plug points for a plug pose (for terms).
  void PointsInSocket(const Pose& X_GP, Points3* out) const;
  int num_evaluations() const { return evaluations_; }

 private:
  const SceneConfig& cfg_;
  const SimTK::SimbodyMatterSubsystem& matter_;
  std::shared_ptr<const ContactAssembly> asm_;
  SimTK::MobilizedBodyIndex plug_;
  Pose X_GS_;
  Eigen::Matrix3d R_GS_ = Eigen::Matrix3d::Identity();
  mutable Points3 p_G_, p_S_, grad_, near_p_, near_g_;
  mutable Eigen::VectorXd dist_, near_d_;
  mutable std::vector<int> near_;
  mutable int evaluations_ = 0;
};

struct ImpedanceGains {
  Vec6d kp, kd;  // (x, y, z, rx, ry, rz)
};

class ImpedanceForce : public SimTK::Force::Custom::Implementation {
 public:
  ImpedanceForce(const SceneConfig& cfg, const SimTK::SimbodyMatterSubsystem& matter,
                 SimTK::MobilizedBodyIndex ee, std::vector<SimTK::MobilizedBodyIndex> arm,
                 std::vector<double> effort, SimTK::MobilizedBodyIndex plug, double plug_mass,
                 Eigen::Vector3d plug_com);
  void SetTarget(const Pose& X_GE_target) { target_ = X_GE_target; }
  const Pose& target() const { return target_; }
  void SetGains(const ImpedanceGains& g) { gains_ = g; }
  const ImpedanceGains& gains() const { return gains_; }
  void SetEnabled(bool on) { enabled_ = on; }
  void SetPlugHeld(bool held) { plug_held_ = held; }
  // The torque of the last evaluation (arm dofs), for diagnostics.
  const Eigen::Matrix<double, 7, 1>& last_tau() const { return last_tau_; }

  void calcForce(const SimTK::State& s, SimTK::Vector_<SimTK::SpatialVec>& body_forces,
                 SimTK::Vector_<SimTK::Vec3>& particle_forces,
                 SimTK::Vector& mobility_forces) const override;
  SimTK::Real calcPotentialEnergy(const SimTK::State&) const override { return 0; }

 private:
  const SceneConfig& cfg_;
  const SimTK::SimbodyMatterSubsystem& matter_;
  SimTK::MobilizedBodyIndex ee_, plug_;
  std::vector<SimTK::MobilizedBodyIndex> arm_;
  std::vector<double> limit_;
  double plug_mass_;
  SimTK::Vec3 plug_com_;
  Pose target_;
  ImpedanceGains gains_;
  bool enabled_ = true, plug_held_ = true;
  mutable SimTK::Vector tau_all_;
  mutable SimTK::Matrix J_, M_;
  mutable Eigen::Matrix<double, 7, 1> last_tau_ = Eigen::Matrix<double, 7, 1>::Zero();
};

// Axis-angle error rotating b onto a (shortest path): aa(q_a q_b^-1).
Eigen::Vector3d RotationError(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

}  // namespace iwm::sim
