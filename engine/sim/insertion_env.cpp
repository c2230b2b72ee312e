#include "sim/insertion_env.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "sim/world.h"

namespace iwm::sim {
namespace {

void PutQuat(const Eigen::Quaterniond& q, double* out) {
  Eigen::Quaterniond c = q.normalized();
  if (c.w() < 0) c.coeffs() = -c.coeffs();
  out[0] = c.x();
  out[1] = c.y();
  out[2] = c.z();
  out[3] = c.w();
}

// AutoMate's 4 keypoints along the plug z: offsets (linspace(0, 1, 4) - 0.5) * scale.
double KeypointDistance(const Pose& a, const Pose& b, double scale) {
  double sum = 0;
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector3d k(0, 0, (i / 3.0 - 0.5) * scale);
    sum += ((a * k) - (b * k)).norm();
  }
  return sum / 4.0;
}

}  // namespace

InsertionEnv::InsertionEnv(std::shared_ptr<const SceneConfig> cfg,
                           std::shared_ptr<const RobotSpec> robot,
                           std::shared_ptr<const ContactAssembly> assembly, Rng rng)
    : cfg_(std::move(cfg)), asm_(std::move(assembly)), robot_(std::move(robot)), rng_(rng) {
  cfg_->Validate();
  socket_filter_ = cfg_->obs_socket_filter == "mean"    ? SocketFilter::kMean
                   : cfg_->obs_socket_filter == "table" ? SocketFilter::kTable
                                                        : SocketFilter::kNone;
  world_ = std::make_unique<World>(*cfg_, robot_, asm_);
  const Eigen::Index n = asm_->plug_points.rows();
  scratch_p_.resize(n, 3);
  scratch_g_.resize(n, 3);
  scratch_d_.resize(n);
  near_p_.resize(n, 3);
}

InsertionEnv::~InsertionEnv() = default;

void InsertionEnv::CheckReset(const ResetSpec& r) const {
  const double hardest = asm_->disassembly_dist + cfg_->reset_extra_height;
  ResetSpec c = r;
  if (c.disp_max < 0) c.disp_max = hardest;
  if (c.disp_min < 0) c.disp_min = c.disp_max;
  IWM_CHECK(c.disp_min <= c.disp_max, "env:set_reset: disp_min must be <= disp_max (got ",
            c.disp_min, " and ", c.disp_max, ")");
  IWM_CHECK(c.disp_max <= 0.5, "env:set_reset: disp_max must be <= 0.5 m (got ", c.disp_max, ")");
  IWM_CHECK(c.xy_noise <= 0.1, "env:set_reset: xy_noise must be <= 0.1 m (got ", c.xy_noise, ")");
}

void InsertionEnv::SetReset(const ResetSpec& r) {
  CheckReset(r);
  reset_ = r;
}

Pose InsertionEnv::GoalPlug() const { return world_->socket_pose(); }

Pose InsertionEnv::GoalFingertip() const {
  return world_->socket_pose() * asm_->X_plug_hand * world_->X_HE();
}

void InsertionEnv::PlaceAt(const Pose& X_GP, int settle_steps) {
  // Start the IK from the reset posture each time, so the result depends only on the target.
  Eigen::Matrix<double, 7, 1> q0;
  for (int i = 0; i < 7; ++i) q0(i) = cfg_->q_reset[i];
  const Pose X_GS = world_->socket_pose();
  world_->BeginPlacement();
  world_->SetSocketPose(X_GS);
  world_->SetArmQ(q0);
  const Pose X_GE = X_GP * asm_->X_plug_hand * world_->X_HE();
  world_->SolveIk(X_GE);
  // Place the plug where the hand actually is (the IK residual is tiny but not zero).
  world_->SetPlugPose(world_->HandPose() * asm_->X_plug_hand.Inverse());
  world_->ZeroVelocities();
  // Hold the placed pose; set before Commit so the integrator starts from a force that does
  // not depend on the previous episode's target.
  const Pose hold = world_->FingertipPose();
  world_->SetTarget(hold);
  world_->Commit();
  for (int i = 0; i < settle_steps; ++i) {
    world_->SetTarget(hold);
    world_->Advance(cfg_->control_dt);
  }
}

void InsertionEnv::Reset() {
  const SceneConfig& c = *cfg_;
  // Socket pose: centre + uniform xy, on the table (+ offset), optional yaw.
  Pose X_GS;
  const bool rnd = reset_.socket_random;
  X_GS.p = Eigen::Vector3d(c.socket_x + (rnd ? rng_.Uniform(-1, 1) * c.socket_xy_range : 0),
                           c.socket_y + (rnd ? rng_.Uniform(-1, 1) * c.socket_xy_range : 0),
                           c.table_z + c.socket_z_offset);
  const double yaw = rnd ? rng_.Uniform(-1, 1) * c.socket_yaw_range : 0.0;
  X_GS.q = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  world_->SetSocketPose(X_GS);

  // Plug displacement d ~ U[min, max] above its inserted pose; xy noise when clear.
  const double hardest = asm_->disassembly_dist + c.reset_extra_height;
  const double dmax = reset_.disp_max < 0 ? hardest : reset_.disp_max;
  const double dmin = reset_.disp_min < 0 ? dmax : reset_.disp_min;
  disp_ = dmin + (dmax - dmin) * rng_.Uniform();
  const double noise = reset_.xy_noise < 0 ? c.plug_xy_noise : reset_.xy_noise;
  Eigen::Vector3d offset(0, 0, disp_);
  if (disp_ > asm_->disassembly_dist) {
    offset.x() = rng_.Uniform(-1, 1) * noise;
    offset.y() = rng_.Uniform(-1, 1) * noise;
  }
  Pose X_GP = X_GS;
  X_GP.p = X_GS * offset;
  PlaceAt(X_GP, c.settle_steps);

  steps_ = 0;
  socket_samples_ = 0;
  socket_p_sum_.setZero();
  socket_q_sum_.setZero();
  terms_ = StepTerms();
  step_limit_hits0_ = world_->step_limit_hits();
  window_.Reset(c.imitation_window, world_->FingertipPose().p - GoalFingertip().p);
  ComputeTerms();
}

void InsertionEnv::CheckAction(const double* a) const {
  for (int i = 0; i < kActionDim; ++i) {
    IWM_CHECK(std::isfinite(a[i]), "pool:step: action ", i + 1, " is not finite (got ", a[i], ")");
    IWM_CHECK(a[i] >= -1.0 && a[i] <= 1.0, "pool:step: action ", i + 1, " is out of range (got ",
              a[i], ", expected [-1, 1])");
  }
}

const StepTerms& InsertionEnv::Step(const double* a) {
  CheckAction(a);
  // AutoMate: target = current fingertip pose + scaled deltas (rotation left-multiplied).
  const Pose X = world_->FingertipPose();
  Pose target = X;
  target.p += cfg_->pos_action_scale * Eigen::Vector3d(a[0], a[1], a[2]);
  const Eigen::Vector3d aa = cfg_->rot_action_scale * Eigen::Vector3d(a[3], a[4], a[5]);
  if (aa.norm() > 1e-6) target.q = (AxisAngleToQuat(aa) * X.q).normalized();
  return StepToTarget(target);
}

const StepTerms& InsertionEnv::StepToTarget(const Pose& target) {
  IWM_CHECK(window_.size() > 0, "env: stepped before its first reset (call Reset first)");
  IWM_CHECK(target.p.allFinite() && target.q.coeffs().allFinite(),
            "env: target pose is not finite");
  const bool was_success = terms_.success_any;
  world_->SetTarget(target);
  std::string failure;
  try {
    world_->Advance(cfg_->control_dt);
  } catch (const iwm::Error& e) {
    failure = e.what();
  }
  ++steps_;
  if (failure.empty()) ComputeTerms();
  terms_.step_limit_steps = static_cast<double>(world_->step_limit_hits() - step_limit_hits0_);
  terms_.success_any = was_success || terms_.success;
  terms_.done = Done::kNone;
  terms_.reason.clear();
  if (!failure.empty()) {
    terms_.done = Done::kDiverged;
    terms_.reason = "diverged: " + failure;
    return terms_;
  }
  if (!world_->StateFinite()) {
    terms_.done = Done::kDiverged;
    terms_.reason = "diverged: state is not finite";
  } else {
    const double v_plug = world_->PlugVelocity().tail<3>().norm();
    const double v_ee = world_->FingertipVelocity().tail<3>().norm();
    if (std::max(v_plug, v_ee) > cfg_->max_speed) {
      terms_.done = Done::kDiverged;
      terms_.reason =
          "diverged: speed " + std::to_string(std::max(v_plug, v_ee)) + " m/s above max_speed";
    } else if (terms_.max_penetration > cfg_->max_penetration) {
      terms_.done = Done::kDiverged;
      terms_.reason = "diverged: penetration " + std::to_string(terms_.max_penetration) +
                      " m above max_penetration";
    } else if (steps_ >= cfg_->episode_steps) {
      terms_.done = Done::kTimeLimit;
      terms_.reason = "time_limit";
    }
  }
  return terms_;
}

void InsertionEnv::ComputeTerms() {
  const Pose X_GP = world_->PlugPose();
  const Pose goal = GoalPlug();
  // Plug points in the socket frame = the goal plug frame (plug and socket share the
  // assembled frame), so one transform serves both SDF queries.
  world_->PointsInSocket(X_GP, &scratch_p_);
  // Penetration: only points inside the socket's box can be inside the socket (broad phase).
  const Eigen::Vector3d lo = asm_->socket_box_min, hi = asm_->socket_box_max;
  Eigen::Index m = 0;
  for (Eigen::Index i = 0; i < scratch_p_.rows(); ++i) {
    const auto r = scratch_p_.row(i);
    if (r(0) >= lo.x() && r(0) <= hi.x() && r(1) >= lo.y() && r(1) <= hi.y() && r(2) >= lo.z() &&
        r(2) <= hi.z())
      near_p_.row(m++) = r;
  }
  terms_.max_penetration = 0;
  if (m > 0) {
    near_p_.conservativeResize(m, 3);
    near_d_.resize(m);
    near_g_.resize(m, 3);
    asm_->socket_sdf->Query(near_p_, &near_d_, &near_g_);
    terms_.max_penetration = std::max(0.0, -near_d_.minCoeff());
    near_p_.conservativeResize(scratch_p_.rows(), 3);
  }
  asm_->plug_sdf->Query(scratch_p_, &scratch_d_, &scratch_g_);
  terms_.sdf_dist = scratch_d_.cwiseMax(0.0).mean();
  terms_.keypoint_dist = KeypointDistance(X_GP, goal, cfg_->keypoint_scale);
  terms_.height = (X_GP.p - goal.p).dot(goal.q * Eigen::Vector3d::UnitZ());
  const double dd = asm_->disassembly_dist;
  terms_.success = terms_.height < cfg_->success_height_fraction * dd &&
                   terms_.keypoint_dist < cfg_->success_keypoint_thresh;
  terms_.engaged = terms_.height < cfg_->engage_height_fraction * dd &&
                   terms_.keypoint_dist < cfg_->engage_keypoint_thresh;
  const Eigen::Vector3d rel = world_->FingertipPose().p - GoalFingertip().p;
  terms_.imitation = 0;
  if (demos_) {
    static thread_local std::vector<double> scratch;
    terms_.imitation = ImitationReward(*demos_, window_, rel, cfg_->soft_dtw_gamma, &scratch);
  }
  window_.Push(rel);
}

void InsertionEnv::Observe(double* o) {
  const Eigen::Matrix<double, 7, 1> q = world_->ArmQ();
  for (int i = 0; i < 7; ++i) o[i] = q(i);
  const Pose ee = world_->FingertipPose();
  for (int i = 0; i < 3; ++i) o[7 + i] = ee.p(i);
  if (cfg_->obs_rotation == "relative") {
    // Relative to the nominal inserted orientation (socket upright): near identity in the
    // whole task, so the w >= 0 canonicalisation is continuous here.
    const Eigen::Quaterniond ref = (asm_->X_plug_hand * world_->X_HE()).q;
    PutQuat(ref.conjugate() * ee.q, o + 10);
  } else {
    PutQuat(ee.q, o + 10);
  }
  // Socket pose with per-step uniform noise (AM-IGE apply_obs_noise).
  const Pose& S = world_->socket_pose();
  Pose noisy;
  for (int i = 0; i < 3; ++i) noisy.p(i) = S.p(i) + rng_.Uniform(-1, 1) * cfg_->obs_pos_noise;
  const double r = rng_.Uniform(-1, 1) * cfg_->obs_rot_noise;
  const double p = rng_.Uniform(-1, 1) * cfg_->obs_rot_noise;
  const double y = rng_.Uniform(-1, 1) * cfg_->obs_rot_noise;
  noisy.q = (S.q * QuatFromRpy(r, p, y)).normalized();
  const Pose seen = ObservedSocket(noisy);
  for (int i = 0; i < 3; ++i) o[14 + i] = seen.p(i);
  PutQuat(seen.q, o + 17);
  // Goal: the fingertip position with the plug inserted, from the observed socket, minus the
  // current fingertip position (AM-IGE's last block).
  const Eigen::Vector3d goal = (seen * asm_->X_plug_hand * world_->X_HE()).p;
  for (int i = 0; i < 3; ++i) o[21 + i] = goal(i) - ee.p(i);
}

Pose InsertionEnv::ObservedSocket(const Pose& noisy) {
  if (socket_filter_ == SocketFilter::kNone) return noisy;
  // The socket does not move within an episode, so the mean of the samples converges on it.
  // q and -q are one rotation: each sample joins the sum on the sum's side, then the
  // normalised sum is the mean orientation (the chordal L2 mean for samples this close).
  Eigen::Vector4d q = noisy.q.coeffs();
  if (socket_samples_ > 0 && q.dot(socket_q_sum_) < 0) q = -q;
  socket_p_sum_ += noisy.p;
  socket_q_sum_ += q;
  ++socket_samples_;
  Pose mean;
  mean.p = socket_p_sum_ / socket_samples_;
  mean.q.coeffs() = socket_q_sum_.normalized();
  if (socket_filter_ == SocketFilter::kTable) {
    // The socket stands on the horizontal table: its z axis is the world's, so only the yaw
    // of the mean orientation is kept (the heading of its x axis in the table plane).
    const Eigen::Vector3d x = mean.q * Eigen::Vector3d::UnitX();
    mean.q =
        Eigen::Quaterniond(Eigen::AngleAxisd(std::atan2(x.y(), x.x()), Eigen::Vector3d::UnitZ()));
  }
  return mean;
}

TruePoses InsertionEnv::Poses() const {
  TruePoses t;
  t.fingertip = world_->FingertipPose();
  t.plug = world_->PlugPose();
  t.socket = world_->socket_pose();
  t.goal_plug = GoalPlug();
  t.goal_fingertip = GoalFingertip();
  t.hand = world_->HandPose();
  return t;
}

Eigen::Matrix<double, 7, 1> InsertionEnv::ArmQ() const { return world_->ArmQ(); }

Pose InsertionEnv::LinkPose(int link) const { return world_->LinkPose(link); }

}  // namespace iwm::sim
