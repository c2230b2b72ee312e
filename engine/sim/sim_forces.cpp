#include "sim/sim_forces.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace iwm::sim {
namespace {

inline Eigen::Vector3d E3(const SimTK::Vec3& v) { return Eigen::Vector3d(v[0], v[1], v[2]); }
inline SimTK::Vec3 S3(const Eigen::Vector3d& v) { return SimTK::Vec3(v.x(), v.y(), v.z()); }

Pose ToPoseLocal(const SimTK::Transform& X) {
  const SimTK::Quaternion q = X.R().convertRotationToQuaternion();
  return Pose(E3(X.p()), Eigen::Quaterniond(q[0], q[1], q[2], q[3]));
}

Eigen::Matrix3d E33(const SimTK::Rotation& R) {
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = R[i][j];
  return m;
}

}  // namespace

Eigen::Vector3d RotationError(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  Eigen::Quaterniond d = a * b.conjugate();
  if (d.w() < 0) d.coeffs() = -d.coeffs();  // shortest path
  return QuatToAxisAngle(d);
}

// ---------------------------------------------------------------- SdfContactForce

SdfContactForce::SdfContactForce(const SceneConfig& cfg,
                                 const SimTK::SimbodyMatterSubsystem& matter,
                                 std::shared_ptr<const ContactAssembly> assembly,
                                 SimTK::MobilizedBodyIndex plug)
    : cfg_(cfg), matter_(matter), asm_(std::move(assembly)), plug_(plug) {
  const Eigen::Index n = asm_->plug_points.rows();
  p_G_.resize(n, 3);
  p_S_.resize(n, 3);
  grad_.resize(n, 3);
  dist_.resize(n);
  near_.reserve(n);
}

void SdfContactForce::SetSocketPose(const Pose& X_GS) {
  X_GS_ = X_GS;
  R_GS_ = X_GS.q.toRotationMatrix();
}

void SdfContactForce::PointsInSocket(const Pose& X_GP, Points3* out) const {
  const Eigen::Matrix3d R_GP = X_GP.q.toRotationMatrix();
  // p_S = R_GS^T (R_GP p_P + p_GP - p_GS); as rows: p_P^T R_SP^T + p_SP^T.
  const Eigen::Matrix3d R_SP = R_GS_.transpose() * R_GP;
  const Eigen::RowVector3d p_SP = (R_GS_.transpose() * (X_GP.p - X_GS_.p)).transpose();
  out->resize(asm_->plug_points.rows(), 3);
  out->noalias() = asm_->plug_points * R_SP.transpose();
  out->rowwise() += p_SP;
}

void SdfContactForce::calcForce(const SimTK::State& s,
                                SimTK::Vector_<SimTK::SpatialVec>& body_forces,
                                SimTK::Vector_<SimTK::Vec3>&, SimTK::Vector&) const {
  ++evaluations_;
  const SimTK::MobilizedBody& plug = matter_.getMobilizedBody(plug_);
  const SimTK::Transform& X_GP = plug.getBodyTransform(s);
  const SimTK::SpatialVec& V_GP = plug.getBodyVelocity(s);
  const Eigen::Matrix3d R_GP = E33(X_GP.R());
  const Eigen::Vector3d p_GP = E3(X_GP.p());
  const Eigen::Vector3d w = E3(V_GP[0]), v = E3(V_GP[1]);

  // All points to ground, then to the socket frame, in two small matrix products.
  p_G_.noalias() = asm_->plug_points * R_GP.transpose();
  p_G_.rowwise() += p_GP.transpose();
  p_S_.noalias() = (p_G_.rowwise() - X_GS_.p.transpose()) * R_GS_;
  // Broad phase: only points inside the socket's box (+1 mm) can touch it.
  const Eigen::Vector3d lo = asm_->socket_box_min.array() - 1e-3;
  const Eigen::Vector3d hi = asm_->socket_box_max.array() + 1e-3;
  near_.clear();
  for (Eigen::Index i = 0; i < p_S_.rows(); ++i) {
    const double x = p_S_(i, 0), y = p_S_(i, 1), z = p_S_(i, 2);
    if (x >= lo.x() && x <= hi.x() && y >= lo.y() && y <= hi.y() && z >= lo.z() && z <= hi.z())
      near_.push_back(static_cast<int>(i));
  }
  dist_.setConstant(1.0);
  if (!near_.empty()) {
    const Eigen::Index m = static_cast<Eigen::Index>(near_.size());
    near_p_.resize(m, 3);  // no reallocation once grown to the point count
    near_g_.resize(m, 3);
    near_d_.resize(m);
    for (Eigen::Index k = 0; k < m; ++k) near_p_.row(k) = p_S_.row(near_[k]);
    asm_->socket_sdf->Query(near_p_, &near_d_, &near_g_);
    for (Eigen::Index k = 0; k < m; ++k) {
      dist_(near_[k]) = near_d_(k);
      grad_.row(near_[k]) = near_g_.row(k);
    }
  }

  const double k = cfg_.contact_stiffness, c = cfg_.contact_dissipation;
  const double eps = cfg_.friction_v_eps;
  Eigen::Vector3d F = Eigen::Vector3d::Zero(), T = Eigen::Vector3d::Zero();
  auto contact = [&](const Eigen::Vector3d& r, const Eigen::Vector3d& n, double depth, double mu) {
    const Eigen::Vector3d vp = v + w.cross(r);
    const double vn = vp.dot(n);
    const double fn = k * depth * std::max(0.0, 1.0 - c * vn);
    if (fn <= 0) return;
    const Eigen::Vector3d vt = vp - vn * n;
    const double vt_norm = vt.norm();
    const Eigen::Vector3d f = fn * n - (mu * fn / std::max(vt_norm, eps)) * vt;
    F += f;
    T += r.cross(f);
  };
  const Eigen::Index n = p_G_.rows();
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d r = p_G_.row(i).transpose() - p_GP;
    if (dist_(i) < 0) {
      Eigen::Vector3d nrm = R_GS_ * grad_.row(i).transpose();
      const double len = nrm.norm();
      if (len > 1e-12) contact(r, nrm / len, -dist_(i), cfg_.socket_friction);
    }
    const double h = p_G_(i, 2) - cfg_.table_z;
    if (h < 0) contact(r, Eigen::Vector3d::UnitZ(), -h, cfg_.table_friction);
  }
  // Velocity damping of the plug (PhysX-style linear and angular damping, 1/s).
  const SimTK::MassProperties& mp = plug.getBodyMassProperties(s);
  const double m = mp.getMass();
  const Eigen::Vector3d com_G = R_GP * E3(mp.getMassCenter());
  const Eigen::Vector3d v_com = v + w.cross(com_G);
  const Eigen::Vector3d f_damp = -cfg_.plug_linear_damping * m * v_com;
  F += f_damp;
  T += com_G.cross(f_damp);
  const SimTK::Inertia I_G = mp.calcCentralInertia().reexpress(~X_GP.R());
  T -= cfg_.plug_angular_damping * E3(I_G * S3(w));
  body_forces[plug_] += SimTK::SpatialVec(S3(T), S3(F));
}

// ---------------------------------------------------------------- ImpedanceForce

ImpedanceForce::ImpedanceForce(const SceneConfig& cfg, const SimTK::SimbodyMatterSubsystem& matter,
                               SimTK::MobilizedBodyIndex ee,
                               std::vector<SimTK::MobilizedBodyIndex> arm,
                               std::vector<double> effort, SimTK::MobilizedBodyIndex plug,
                               double plug_mass, Eigen::Vector3d plug_com)
    : cfg_(cfg),
      matter_(matter),
      ee_(ee),
      plug_(plug),
      arm_(std::move(arm)),
      plug_mass_(plug_mass),
      plug_com_(S3(plug_com)) {
  IWM_CHECK(arm_.size() == 7, "sim: the impedance controller needs a 7-dof arm (got ", arm_.size(),
            " movable joints)");
  limit_.resize(7);
  for (int i = 0; i < 7; ++i) {
    double lim = cfg_.torque_limit;
    if (cfg_.use_effort_limits && i < static_cast<int>(effort.size()) && effort[i] > 0)
      lim = std::min(lim, effort[i]);
    limit_[i] = lim;
  }
  gains_ = {cfg_.kp, cfg_.kd};
}

void ImpedanceForce::calcForce(const SimTK::State& s, SimTK::Vector_<SimTK::SpatialVec>&,
                               SimTK::Vector_<SimTK::Vec3>&, SimTK::Vector& mobility_forces) const {
  if (!enabled_) return;
  const SimTK::MobilizedBody& ee = matter_.getMobilizedBody(ee_);
  const SimTK::Transform& X_GE = ee.getBodyTransform(s);
  const SimTK::SpatialVec& V_GE = ee.getBodyVelocity(s);
  const Pose P = ToPoseLocal(X_GE);
  const Eigen::Vector3d e_p = target_.p - P.p;
  const Eigen::Vector3d e_r = RotationError(target_.q, P.q);
  const Eigen::Vector3d w = E3(V_GE[0]), v = E3(V_GE[1]);
  Eigen::Vector3d force, moment;
  for (int i = 0; i < 3; ++i) {
    force(i) = gains_.kp[i] * e_p(i) - gains_.kd[i] * v(i);
    moment(i) = gains_.kp[3 + i] * e_r(i) - gains_.kd[3 + i] * w(i);
  }
  if (cfg_.plug_weight_feedforward && cfg_.grasp && plug_held_) {
    // Carry the plug's weight: an upward force m g at the plug's mass centre.
    const SimTK::Transform& X_GP = matter_.getMobilizedBody(plug_).getBodyTransform(s);
    const Eigen::Vector3d c = E3(X_GP * plug_com_);
    const Eigen::Vector3d f(0, 0, plug_mass_ * 9.81);
    force += f;
    moment += (c - P.p).cross(f);
  }
  matter_.multiplyByFrameJacobianTranspose(s, ee_, SimTK::Vec3(0),
                                           SimTK::SpatialVec(S3(moment), S3(force)), tau_all_);
  Eigen::Matrix<double, 7, 1> tau;
  for (int i = 0; i < 7; ++i) {
    const int u = matter_.getMobilizedBody(arm_[i]).getFirstUIndex(s);
    tau(i) = tau_all_[u];
  }
  if (cfg_.null_space) {
    // tau += (I - J^T Lambda J M^-1) M (kp (q0 - q) - kd qd)  (AM-IL's form), arm block only.
    matter_.calcFrameJacobian(s, ee_, SimTK::Vec3(0), J_);
    matter_.calcM(s, M_);
    Eigen::Matrix<double, 6, 7> J;
    Eigen::Matrix<double, 7, 7> M;
    Eigen::Matrix<double, 7, 1> q, qd;
    for (int i = 0; i < 7; ++i) {
      const int ui = matter_.getMobilizedBody(arm_[i]).getFirstUIndex(s);
      const int qi = matter_.getMobilizedBody(arm_[i]).getFirstQIndex(s);
      for (int r = 0; r < 6; ++r) J(r, i) = J_(r, ui);
      for (int j = 0; j < 7; ++j)
        M(i, j) = M_(ui, matter_.getMobilizedBody(arm_[j]).getFirstUIndex(s));
      q(i) = s.getQ()[qi];
      qd(i) = s.getU()[ui];
    }
    const Eigen::Matrix<double, 7, 7> Minv = M.inverse();
    const Eigen::Matrix<double, 6, 6> Lambda = (J * Minv * J.transpose()).inverse();
    Eigen::Matrix<double, 7, 1> u_null;
    for (int i = 0; i < 7; ++i) {
      const double e = std::remainder(cfg_.q_null[i] - q(i), 2 * M_PI);
      u_null(i) = cfg_.kp_null * e - cfg_.kd_null * qd(i);
    }
    const Eigen::Matrix<double, 7, 7> N =
        Eigen::Matrix<double, 7, 7>::Identity() - J.transpose() * Lambda * J * Minv;
    tau += N * (M * u_null);
  }
  for (int i = 0; i < 7; ++i) {
    tau(i) = std::clamp(tau(i), -limit_[i], limit_[i]);
    mobility_forces[matter_.getMobilizedBody(arm_[i]).getFirstUIndex(s)] += tau(i);
  }
  last_tau_ = tau;
}

}  // namespace iwm::sim
