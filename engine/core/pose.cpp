#include "core/pose.h"

#include <cmath>

namespace iwm {

Eigen::Vector3d QuatToAxisAngle(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const double s = q.vec().norm();
  if (s < 1e-12) return 2.0 * q.vec();
  const double angle = 2.0 * std::atan2(s, q.w());
  return q.vec() / s * angle;
}

Eigen::Quaterniond AxisAngleToQuat(const Eigen::Vector3d& aa) {
  const double angle = aa.norm();
  if (angle < 1e-12) {
    Eigen::Quaterniond q(1.0, 0.5 * aa.x(), 0.5 * aa.y(), 0.5 * aa.z());
    return q.normalized();
  }
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, aa / angle));
}

Eigen::Quaterniond QuatFromRpy(double roll, double pitch, double yaw) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                            Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                            Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()));
}

double QuatAngle(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  const double d = std::abs(a.normalized().dot(b.normalized()));
  return 2.0 * std::acos(std::min(1.0, d));
}

}  // namespace iwm
