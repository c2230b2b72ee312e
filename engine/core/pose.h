// Pose and quaternion helpers on Eigen (double). Quaternions are stored (x, y, z, w) in
// arrays crossing to Lua and files unless a name says WFirst; Eigen::Quaterniond
// internally. A Pose is X_AB: the frame B measured in A (p_AB, R_AB).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace iwm {

struct Pose {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();

  Pose() = default;
  Pose(const Eigen::Vector3d& p_, const Eigen::Quaterniond& q_) : p(p_), q(q_.normalized()) {}

  Pose operator*(const Pose& o) const { return Pose(p + q * o.p, q * o.q); }
  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return p + q * x; }
  Pose Inverse() const {
    const Eigen::Quaterniond qi = q.conjugate();
    return Pose(-(qi * p), qi);
  }
};

// Axis-angle vector (axis * angle) of a quaternion, angle in [0, pi].
Eigen::Vector3d QuatToAxisAngle(const Eigen::Quaterniond& q);
Eigen::Quaterniond AxisAngleToQuat(const Eigen::Vector3d& aa);
// Quaternion from roll-pitch-yaw (extrinsic X, then Y, then Z), as URDF defines rpy.
Eigen::Quaterniond QuatFromRpy(double roll, double pitch, double yaw);
// Angle between two orientations in [0, pi].
double QuatAngle(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

}  // namespace iwm
