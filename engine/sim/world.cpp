#include "sim/world.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace iwm::sim {
namespace {

inline Eigen::Vector3d E3(const SimTK::Vec3& v) { return Eigen::Vector3d(v[0], v[1], v[2]); }
inline SimTK::Vec3 S3(const Eigen::Vector3d& v) { return SimTK::Vec3(v.x(), v.y(), v.z()); }

SimTK::Vec6 S6(const Vec6d& a) { return SimTK::Vec6(a[0], a[1], a[2], a[3], a[4], a[5]); }

RobotBuildOptions BuildOptions(const SceneConfig& cfg, const RobotSpec& robot,
                               const ContactAssembly& a) {
  RobotBuildOptions o;
  o.stop_stiffness = cfg.joint_stop_stiffness;
  o.stop_dissipation = cfg.joint_stop_dissipation;
  // The gripper's prismatic joints are closed kinematically on the plug: each finger sits at
  // half the plug's width (within its travel).
  for (const auto& j : robot.joints) {
    if (j.type != JointType::kPrismatic) continue;
    double v = 0.5 * a.plug_width;
    if (j.has_limits) v = std::clamp(v, j.lower, j.upper);
    o.locked[j.name] = v;
  }
  return o;
}

constexpr int kInternalStepLimit = 500;  // CPodes' steps per stepTo call (its default mxstep)

std::unique_ptr<SimTK::Integrator> MakeIntegrator(const SceneConfig& cfg,
                                                  SimTK::MultibodySystem& sys) {
  std::unique_ptr<SimTK::Integrator> integ;
  if (cfg.integrator == "cpodes")
    integ =
        std::make_unique<SimTK::CPodesIntegrator>(sys, SimTK::CPodes::BDF, SimTK::CPodes::Newton);
  else if (cfg.integrator == "semi_explicit_euler2")
    integ = std::make_unique<SimTK::SemiExplicitEuler2Integrator>(sys);
  else if (cfg.integrator == "rk_merson")
    integ = std::make_unique<SimTK::RungeKuttaMersonIntegrator>(sys);
  else
    Fail("sim.scene: unknown integrator (got '", cfg.integrator,
         "', expected cpodes, semi_explicit_euler2 or rk_merson)");
  integ->setAccuracy(cfg.accuracy);
  integ->setMaximumStepSize(cfg.max_step);
  if (cfg.integrator == "cpodes") integ->setInternalStepLimit(kInternalStepLimit);
  integ->setAllowInterpolation(false);  // end each control period exactly on its boundary
  return integ;
}

}  // namespace

World::World(const SceneConfig& cfg, std::shared_ptr<const RobotSpec> robot,
             std::shared_ptr<const ContactAssembly> assembly)
    : cfg_(cfg),
      robot_(std::move(robot)),
      asm_(std::move(assembly)),
      matter_(system_),
      forces_(system_) {
  asm_->Check();
  const int ee_link = robot_->FindLink(cfg.ee_link), hand_link = robot_->FindLink(cfg.hand_link);
  IWM_CHECK(ee_link >= 0, "sim.scene: ee_link '", cfg.ee_link, "' is not a link of ",
            robot_->source);
  IWM_CHECK(hand_link >= 0, "sim.scene: hand_link '", cfg.hand_link, "' is not a link of ",
            robot_->source);
  built_ = BuildRobot(*robot_, matter_, forces_, matter_.Ground(), SimTK::Transform(),
                      BuildOptions(cfg, *robot_, *asm_));
  IWM_CHECK(built_.num_dofs() == 7, "sim: ", robot_->source, " has ", built_.num_dofs(),
            " movable joints besides the fingers (expected 7)");
  ee_ = built_.link_body[ee_link];
  hand_ = built_.link_body[hand_link];

  // The plug: a free body. Simbody wants its inertia about the body origin.
  const SimTK::Vec3 com = S3(asm_->plug_com);
  const Eigen::Matrix3d& I = asm_->plug_inertia;
  const SimTK::Inertia I_com(SimTK::Vec3(I(0, 0), I(1, 1), I(2, 2)),
                             SimTK::Vec3(I(0, 1), I(0, 2), I(1, 2)));
  SimTK::Body::Rigid plug_body(
      SimTK::MassProperties(asm_->plug_mass, com, I_com.shiftFromMassCenter(com, asm_->plug_mass)));
  SimTK::MobilizedBody::Free plug(matter_.Ground(), SimTK::Transform(), plug_body,
                                  SimTK::Transform());
  plug_ = plug.getMobilizedBodyIndex();

  // Gravity on the plug only: the robot is gravity compensated (AutoMate turns it off).
  SimTK::Force::Gravity gravity(forces_, matter_, -SimTK::ZAxis, 9.81);
  for (const auto& b : built_.link_body) gravity.setDefaultBodyIsExcluded(b, true);

  // The grasp: hand frame H on the hand, X_PH on the plug.
  if (cfg.grasp)
    bushing_ = SimTK::Force::LinearBushing(forces_, matter_.getMobilizedBody(hand_),
                                           SimTK::Transform(), plug, ToTransform(asm_->X_plug_hand),
                                           S6(cfg.bushing_stiffness), S6(cfg.bushing_damping));
  contact_ = new SdfContactForce(cfg_, matter_, asm_, plug_);
  SimTK::Force::Custom(forces_, contact_);
  ctrl_ = new ImpedanceForce(cfg_, matter_, ee_, built_.dof_body, built_.effort, plug_,
                             asm_->plug_mass, asm_->plug_com);
  SimTK::Force::Custom(forces_, ctrl_);

  system_.realizeTopology();
  work_ = system_.getDefaultState();
  default_ = work_;
  system_.realize(work_, SimTK::Stage::Position);
  const SimTK::Transform X_GH = matter_.getMobilizedBody(hand_).getBodyTransform(work_);
  const SimTK::Transform X_GE = matter_.getMobilizedBody(ee_).getBodyTransform(work_);
  X_HE_ = ToPose(~X_GH * X_GE);
  integ_ = MakeIntegrator(cfg_, system_);
}

World::~World() = default;

void World::BeginPlacement() {
  work_ = default_;
  running_ = false;
}

const SimTK::State& World::Current() const {
  if (running_) return integ_->getState();
  system_.realize(work_, SimTK::Stage::Velocity);
  return work_;
}

void World::SetArmQ(const Vector7d& q) {
  if (running_) {
    work_ = integ_->getState();
    running_ = false;
  }
  for (int i = 0; i < 7; ++i) matter_.getMobilizedBody(built_.dof_body[i]).setOneQ(work_, 0, q(i));
}

void World::SetPlugPose(const Pose& X_GP) {
  if (running_) {
    work_ = integ_->getState();
    running_ = false;
  }
  system_.realize(work_, SimTK::Stage::Instance);
  matter_.getMobilizedBody(plug_).setQToFitTransform(work_, ToTransform(X_GP));
}

void World::ZeroVelocities() {
  if (running_) {
    work_ = integ_->getState();
    running_ = false;
  }
  work_.updU() = 0;
}

void World::Commit() {
  // Every placement starts a fresh run from t = 0 with a fresh integrator (CPodes keeps step
  // size history across initialize()), so nothing depends on what the env did before.
  work_.setTime(0.0);
  integ_ = MakeIntegrator(cfg_, system_);
  system_.realize(work_, SimTK::Stage::Acceleration);
  integ_->initialize(work_);
  running_ = true;
}

double World::SolveIk(const Pose& target) {
  if (running_) {
    work_ = integ_->getState();
    running_ = false;
  }
  const double lambda2 = cfg_.ik_damping * cfg_.ik_damping;
  SimTK::Matrix J_all;
  Eigen::Matrix<double, 6, 7> J;
  Eigen::Matrix<double, 6, 1> e;
  double err = 1e300;
  for (int it = 0; it < cfg_.ik_iterations; ++it) {
    system_.realize(work_, SimTK::Stage::Position);
    const Pose X = ToPose(matter_.getMobilizedBody(ee_).getBodyTransform(work_));
    e.head<3>() = RotationError(target.q, X.q);
    e.tail<3>() = target.p - X.p;
    err = e.norm();
    if (err < 1e-9) break;
    matter_.calcFrameJacobian(work_, ee_, SimTK::Vec3(0), J_all);
    for (int i = 0; i < 7; ++i) {
      const int u = matter_.getMobilizedBody(built_.dof_body[i]).getFirstUIndex(work_);
      for (int r = 0; r < 6; ++r) J(r, i) = J_all(r, u);
    }
    const Eigen::Matrix<double, 6, 6> A =
        J * J.transpose() + lambda2 * Eigen::Matrix<double, 6, 6>::Identity();
    const Eigen::Matrix<double, 7, 1> dq = J.transpose() * A.ldlt().solve(e);
    for (int i = 0; i < 7; ++i) {
      const SimTK::MobilizedBody& b = matter_.getMobilizedBody(built_.dof_body[i]);
      const double q = std::clamp(b.getOneQ(work_, 0) + dq(i), built_.lower[i], built_.upper[i]);
      b.setOneQ(work_, 0, q);
    }
  }
  system_.realize(work_, SimTK::Stage::Position);
  const Pose X = ToPose(matter_.getMobilizedBody(ee_).getBodyTransform(work_));
  return (target.p - X.p).norm() + RotationError(target.q, X.q).norm();
}

void World::Advance(double dt) {
  if (!running_) Commit();
  const double t_end = integ_->getTime() + dt;
  // The target changed, so the controller force jumps. With integrator_restart the integrator
  // restarts here (CPodes then rebuilds its Jacobian: ~2.5x the force evaluations); without, it
  // meets the jump inside its first step and its error control shortens that step. Both are
  // error controlled; docs/sim.md compares them.
  if (cfg_.integrator_restart) integ_->reinitialize(SimTK::Stage::Dynamics, false);
  try {
    // The first stepTo after (re)initialise returns at once (native-stack.md 10.2). A stiff
    // contact state can make CPodes take thousands of tiny steps (seen on AutoMate 00319, whose
    // meshes overlap): bound the attempts per control step so a pool never hangs.
    const int attempts0 = integ_->getNumStepsAttempted();
    // Steps the interval needs at the step cap: CPodes' internal step limit (mxstep) reached in
    // an interval that needs far fewer means its error control is crawling (stiff contact):
    // that only printed "[CPODES ERROR] mxstep steps taken" and the loop went on. A long
    // interval (a test's Advance(1.5)) simply takes more than the limit, in several calls.
    const double needed = (t_end - integ_->getTime()) / cfg_.max_step;
    bool hit = false;
    while (integ_->getTime() < t_end - 1e-12) {
      const SimTK::Integrator::SuccessfulStepStatus status = integ_->stepTo(t_end);
      const bool crawling =
          status == SimTK::Integrator::ReachedStepLimit && needed <= kInternalStepLimit / 2;
      if (crawling && !hit) {  // counted once per control step
        hit = true;
        ++step_limit_hits_;
      }
      IWM_CHECK(!cfg_.step_limit_diverges || !crawling,
                "sim: integrator reached its internal step limit (CPodes mxstep, ",
                kInternalStepLimit, " steps) at t = ", integ_->getTime(), " before ", t_end, " (",
                integ_->getNumStepsAttempted() - attempts0, " step attempts where ",
                std::ceil(needed), " steps of max_step would do)");
      const int attempts = integ_->getNumStepsAttempted() - attempts0;
      IWM_CHECK(attempts <= cfg_.max_steps_per_control,
                "sim: integrator stalled at t = ", integ_->getTime(), " (", attempts,
                " step attempts in one control step, limit ", cfg_.max_steps_per_control, ")");
    }
  } catch (const iwm::Error&) {
    throw;
  } catch (const std::exception& e) {
    Fail("sim: integrator failed at t = ", integ_->getTime(), " (", e.what(), ")");
  }
}

Vector7d World::ArmQ() const {
  const SimTK::State& s = Current();
  Vector7d q;
  for (int i = 0; i < 7; ++i) q(i) = matter_.getMobilizedBody(built_.dof_body[i]).getOneQ(s, 0);
  return q;
}

Vector7d World::ArmU() const {
  const SimTK::State& s = Current();
  Vector7d u;
  for (int i = 0; i < 7; ++i) u(i) = matter_.getMobilizedBody(built_.dof_body[i]).getOneU(s, 0);
  return u;
}

Pose World::FingertipPose() const {
  return ToPose(matter_.getMobilizedBody(ee_).getBodyTransform(Current()));
}

Eigen::Matrix<double, 6, 1> World::FingertipVelocity() const {
  const SimTK::SpatialVec& V = matter_.getMobilizedBody(ee_).getBodyVelocity(Current());
  Eigen::Matrix<double, 6, 1> out;
  out << E3(V[0]), E3(V[1]);
  return out;
}

Pose World::PlugPose() const {
  return ToPose(matter_.getMobilizedBody(plug_).getBodyTransform(Current()));
}

Eigen::Matrix<double, 6, 1> World::PlugVelocity() const {
  const SimTK::SpatialVec& V = matter_.getMobilizedBody(plug_).getBodyVelocity(Current());
  Eigen::Matrix<double, 6, 1> out;
  out << E3(V[0]), E3(V[1]);
  return out;
}

Pose World::HandPose() const {
  return ToPose(matter_.getMobilizedBody(hand_).getBodyTransform(Current()));
}

Pose World::LinkPose(int link) const {
  IWM_CHECK(link >= 0 && link < static_cast<int>(built_.link_body.size()),
            "sim: link index out of range (got ", link, ")");
  return ToPose(matter_.getMobilizedBody(built_.link_body[link]).getBodyTransform(Current()));
}

double World::time() const { return running_ ? integ_->getTime() : work_.getTime(); }

bool World::StateFinite() const {
  const SimTK::State& s = Current();
  for (int i = 0; i < s.getNQ(); ++i)
    if (!std::isfinite(s.getQ()[i])) return false;
  for (int i = 0; i < s.getNU(); ++i)
    if (!std::isfinite(s.getU()[i])) return false;
  return true;
}

long World::integrator_steps() const { return integ_->getNumStepsTaken(); }

}  // namespace iwm::sim
