// Ours (Simbody + SDF contact) against MuJoCo 2.2 (Debian's libmujoco-dev) on the same task, in
// one run: the Franka of models/franka_panda/panda.urdf holding our generated square peg
// (20 mm, 0.5 mm clearance) above its socket, 60 Hz control, the scripted oracle (align above,
// then descend), AutoMate's impedance law tau = J^T (Kp e - Kd v) + the plug-weight
// feedforward, clamped per joint.
//   BM_Ours/0        InsertionEnv::Step: physics + observation + reward terms
//   BM_Ours/1        World::Advance only (physics)
//   BM_MuJoCo        tests/bench/sim_mujoco_scene.xml: the arm (same kinematics and
//                    inertias), the peg and the socket from boxes, 10 substeps of 1/600 s,
//                    the impedance law evaluated at every substep (ours: at every force
//                    evaluation of CPodes, step capped at 2 ms)
// Every episode of both starts from the same state: our env's reset (socket pose, plug pose,
// arm joints) is copied into MuJoCo, so both run the same 128-step episodes. Counters: the
// share of episodes that end inserted (plug within 2 mm of its goal height), which shows that
// both simulate the task and not a plug flying off. Items = control steps.
#include <benchmark/benchmark.h>
#include <mujoco/mujoco.h>

#include <cmath>
#include <cstdio>
#include <memory>

#include "assets/generator.h"
#include "sim/asset_adapter.h"
#include "sim/insertion_env.h"
#include "sim/sim_forces.h"
#include "sim/world.h"

namespace iwm::sim {
namespace {

const std::string kPanda = std::string(IWM_SOURCE_DIR) + "/models/franka_panda/panda.urdf";
const std::string kScene = std::string(IWM_SOURCE_DIR) + "/tests/bench/sim_mujoco_scene.xml";
constexpr int kSubsteps = 10;
constexpr int kEpisode = 128;
constexpr double kControlDt = 1.0 / 60;

std::shared_ptr<const RobotSpec> Panda() {
  static auto spec = std::make_shared<const RobotSpec>(LoadUrdf(kPanda));
  return spec;
}

// The generated square peg whose boxes the MJCF scene reproduces.
std::shared_ptr<const ContactAssembly> SquarePeg() {
  static std::shared_ptr<const ContactAssembly> a = [] {
    assets::ShapeParams p;
    p.family = "square";
    p.size_m = 0.02;
    p.plug_height_m = 0.03;
    p.pocket_depth_m = 0.015;
    p.floor_m = 0.005;
    p.wall_m = 0.006;
    p.clearance_m = 0.0005;
    p.grip_depth_m = 0.01;
    assets::Assembly as = assets::BuildAssembly(p, "90001");
    return FromAssetsAssembly(as, AdapterOptions{});
  }();
  return a;
}

// The oracle of bench/sim_bench.cpp and lua/iwm/oracle.lua: align, then descend.
void Oracle(const Pose& tip, const Pose& goal_tip, double height, double dd, double* a) {
  const Eigen::Vector3d e = goal_tip.p - tip.p;
  Eigen::Vector3d d = e;
  if (e.head<2>().norm() > 0.0007 && height > dd - 0.002)
    d.z() = std::max(0.0, dd + 0.004 - height);
  else
    d.z() = std::max(e.z(), -0.006);
  const Eigen::Vector3d r = RotationError(goal_tip.q, tip.q);
  for (int k = 0; k < 3; ++k) {
    a[k] = std::clamp(d(k) / 0.01, -1.0, 1.0);
    a[3 + k] = std::clamp(r(k) / 0.01, -1.0, 1.0);
  }
}

// AM-IGE's action: target = current pose + 0.01 a (position), quat(0.01 a_rot) * q.
Pose ActionTarget(const Pose& tip, const double* a) {
  Pose t = tip;
  t.p += 0.01 * Eigen::Vector3d(a[0], a[1], a[2]);
  const Eigen::Vector3d w = 0.01 * Eigen::Vector3d(a[3], a[4], a[5]);
  if (w.norm() > 1e-6)
    t.q = (Eigen::Quaterniond(Eigen::AngleAxisd(w.norm(), w.normalized())) * tip.q).normalized();
  return t;
}

void BM_Ours(benchmark::State& state) {
  const bool physics_only = state.range(0) != 0;
  state.SetLabel(physics_only ? "ours: physics (World::Advance)" : "ours: InsertionEnv::Step");
  InsertionEnv env(std::make_shared<SceneConfig>(), Panda(), SquarePeg(), Rng(11));
  env.Reset();
  const double dd = env.assembly().disassembly_dist;
  int k = 0;
  long episodes = 0, inserted = 0;
  double a[6];
  for (auto _ : state) {
    const TruePoses p = env.Poses();
    const double h = (p.plug.p - p.goal_plug.p).z();
    Oracle(p.fingertip, p.goal_fingertip, h, dd, a);
    if (physics_only) {
      env.world().SetTarget(ActionTarget(p.fingertip, a));
      env.world().Advance(kControlDt);
    } else {
      env.Step(a);
    }
    if (++k == kEpisode) {
      state.PauseTiming();
      const TruePoses q = env.Poses();
      ++episodes;
      if (std::abs((q.plug.p - q.goal_plug.p).z()) < 0.002) ++inserted;
      env.Reset();
      k = 0;
      state.ResumeTiming();
    }
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["episodes"] = double(episodes);
  state.counters["inserted"] = episodes ? double(inserted) / episodes : -1;
}
BENCHMARK(BM_Ours)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(4.0);

// ---- MuJoCo

struct MjDel {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
  void operator()(mjData* d) const { mj_deleteData(d); }
};

class MjTwin {
 public:
  MjTwin() {
    char err[1000] = "";
    m_.reset(mj_loadXML(kScene.c_str(), nullptr, err, sizeof(err)));
    if (!m_) throw std::runtime_error("sim_mujoco_bench: cannot load " + kScene + ": " + err);
    d_.reset(mj_makeData(m_.get()));
    site_ = mj_name2id(m_.get(), mjOBJ_SITE, "fingertip");
    hand_ = mj_name2id(m_.get(), mjOBJ_BODY, "panda_hand");
    plug_ = mj_name2id(m_.get(), mjOBJ_BODY, "plug");
    socket_ = mj_name2id(m_.get(), mjOBJ_BODY, "socket");
    lf_ = mj_name2id(m_.get(), mjOBJ_BODY, "panda_leftfinger");
    rf_ = mj_name2id(m_.get(), mjOBJ_BODY, "panda_rightfinger");
    weld_ = mj_name2id(m_.get(), mjOBJ_EQUALITY, "grasp");
    plug_qadr_ = m_->jnt_qposadr[m_->body_jntadr[plug_]];
    plug_mass_ = m_->body_mass[plug_];
    jacp_.resize(3 * m_->nv);
    jacr_.resize(3 * m_->nv);
  }

  double plug_mass() const { return plug_mass_; }
  // MuJoCo's plug placement minus ours (the two arms' kinematics agree when this is ~0).
  const Eigen::Vector3d& plug_offset() const { return plug_offset_; }
  int ncon() const { return d_->ncon; }

  // Copies our env's state (just after its reset): socket, plug, arm, grasp and finger width.
  void ResetFrom(const InsertionEnv& env, bool swap_weld) {
    mjModel* m = m_.get();
    mjData* d = d_.get();
    mj_resetData(m, d);
    const TruePoses p = env.Poses();
    SetPose(m->body_pos + 3 * socket_, m->body_quat + 4 * socket_, p.socket);
    const double half = std::clamp(env.assembly().plug_width / 2, 0.0, 0.04);
    m->body_pos[3 * lf_ + 1] = half;
    m->body_pos[3 * rf_ + 1] = -half;
    const Eigen::Matrix<double, 7, 1> q = env.ArmQ();
    for (int j = 0; j < 7; ++j) d->qpos[j] = q(j);
    // Weld: the plug's pose in the hand frame (the grasp inverted), or its inverse.
    const Pose X_PH = env.assembly().X_plug_hand;
    Pose X_HP;
    X_HP.q = X_PH.q.conjugate();
    X_HP.p = -(X_HP.q * X_PH.p);
    double* e = m->eq_data + mjNEQDATA * weld_;
    e[0] = e[1] = e[2] = 0;
    SetPose(e + 3, e + 6, swap_weld ? X_PH : X_HP);
    e[10] = 1;  // torquescale
    // The plug exactly at the grasp of MuJoCo's hand (ours sits within a bushing deflection
    // of it, micrometres).
    mj_kinematics(m, d);
    const double* hp = d->xpos + 3 * hand_;
    const double* hq = d->xquat + 4 * hand_;
    const Pose X_GH(Eigen::Vector3d(hp[0], hp[1], hp[2]),
                    Eigen::Quaterniond(hq[0], hq[1], hq[2], hq[3]));
    SetPose(d->qpos + plug_qadr_, d->qpos + plug_qadr_ + 3, X_GH * X_HP);
    plug_offset_ = (X_GH * X_HP).p - p.plug.p;
    // Robot gravity compensation: +m g at every robot body's centre of mass.
    for (int b = 1; b < m->nbody; ++b) {
      const bool robot = b != plug_ && b != socket_;
      for (int k = 0; k < 6; ++k) d->xfrc_applied[6 * b + k] = 0;
      if (robot) d->xfrc_applied[6 * b + 2] = m->body_mass[b] * -m->opt.gravity[2];
    }
    mj_forward(m, d);
    target_ = Fingertip();
  }

  // Largest violation of the weld constraint now (m, rad-ish): ~0 when the placement is right.
  double WeldViolation() const {
    double v = 0;
    for (int i = 0; i < d_->nefc; ++i)
      if (d_->efc_type[i] == mjCNSTR_EQUALITY) v = std::max(v, std::abs(d_->efc_pos[i]));
    return v;
  }

  Pose Fingertip() const {
    Pose X;
    const double* p = d_->site_xpos + 3 * site_;
    const double* R = d_->site_xmat + 9 * site_;
    Eigen::Matrix3d M;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) M(r, c) = R[3 * r + c];
    X.p = Eigen::Vector3d(p[0], p[1], p[2]);
    X.q = Eigen::Quaterniond(M);
    return X;
  }
  Pose Plug() const {
    const double* p = d_->xpos + 3 * plug_;
    const double* q = d_->xquat + 4 * plug_;
    return Pose(Eigen::Vector3d(p[0], p[1], p[2]), Eigen::Quaterniond(q[0], q[1], q[2], q[3]));
  }

  // One control step: the target from the action, then the impedance law at every substep.
  void Step(const double* a) {
    target_ = ActionTarget(Fingertip(), a);
    mjModel* m = m_.get();
    mjData* d = d_.get();
    for (int s = 0; s < kSubsteps; ++s) {
      mj_step1(m, d);
      Impedance();
      mj_step2(m, d);
    }
  }

 private:
  static void SetPose(double* p, double* q, const Pose& X) {
    p[0] = X.p.x(), p[1] = X.p.y(), p[2] = X.p.z();
    q[0] = X.q.w(), q[1] = X.q.x(), q[2] = X.q.y(), q[3] = X.q.z();
  }

  void Impedance() {
    const mjModel* m = m_.get();
    mjData* d = d_.get();
    mj_jacSite(m, d, jacp_.data(), jacr_.data(), site_);
    const Pose X = Fingertip();
    const Eigen::Vector3d ep = target_.p - X.p;
    const Eigen::Vector3d er = RotationError(target_.q, X.q);
    Eigen::Vector3d v = Eigen::Vector3d::Zero(), w = Eigen::Vector3d::Zero();
    const int nv = m->nv;
    for (int r = 0; r < 3; ++r)
      for (int j = 0; j < 7; ++j) {
        v(r) += jacp_[r * nv + j] * d->qvel[j];
        w(r) += jacr_[r * nv + j] * d->qvel[j];
      }
    double F[6];
    for (int r = 0; r < 3; ++r) {
      F[r] = 1000 * ep(r) - 63.2 * v(r);
      F[3 + r] = 50 * er(r) - 1.41 * w(r);
    }
    F[2] += plug_mass_ * -m->opt.gravity[2];  // the hand carries the held plug's weight
    for (int j = 0; j < nv; ++j) d->qfrc_applied[j] = 0;
    for (int j = 0; j < 7; ++j) {
      double tau = 0;
      for (int r = 0; r < 3; ++r) tau += jacp_[r * nv + j] * F[r] + jacr_[r * nv + j] * F[3 + r];
      const double lim = j < 4 ? 87.0 : 12.0;  // URDF efforts (below the 100 N m clamp)
      d->qfrc_applied[j] = std::clamp(tau, -lim, lim);
    }
  }

  std::unique_ptr<mjModel, MjDel> m_;
  std::unique_ptr<mjData, MjDel> d_;
  int site_ = -1, hand_ = -1, plug_ = -1, socket_ = -1, lf_ = -1, rf_ = -1, weld_ = -1;
  int plug_qadr_ = 0;
  double plug_mass_ = 0;
  Eigen::Vector3d plug_offset_ = Eigen::Vector3d::Zero();
  std::vector<double> jacp_, jacr_;
  Pose target_;
};

void BM_MuJoCo(benchmark::State& state) {
  InsertionEnv env(std::make_shared<SceneConfig>(), Panda(), SquarePeg(), Rng(11));
  env.Reset();
  MjTwin mj;
  // Which weld convention places the plug exactly at the grasp: checked, not assumed.
  mj.ResetFrom(env, false);
  bool swap = false;
  const double v0 = mj.WeldViolation();
  if (v0 > 1e-6) {
    mj.ResetFrom(env, true);
    swap = true;
    if (mj.WeldViolation() > 1e-6) {
      std::fprintf(stderr, "weld violation %g / %g\n", v0, mj.WeldViolation());
      state.SkipWithError("the weld does not hold the plug at the grasp in either convention");
      return;
    }
  }
  if (mj.plug_offset().norm() > 1e-3) {
    std::fprintf(stderr, "plug offset %g m\n", mj.plug_offset().norm());
    state.SkipWithError("MuJoCo's arm does not reach our arm's fingertip pose (kinematics differ)");
    return;
  }
  const double offset_um = mj.plug_offset().norm() * 1e6;
  state.SetLabel("MuJoCo " + std::string(mj_versionString()) + ", " + std::to_string(kSubsteps) +
                 " substeps");
  const double dd = env.assembly().disassembly_dist;
  const TruePoses p0 = env.Poses();
  Pose goal_tip = p0.goal_fingertip, goal_plug = p0.goal_plug;
  int k = 0;
  long episodes = 0, inserted = 0, contacts = 0;
  double a[6];
  for (auto _ : state) {
    const Pose tip = mj.Fingertip();
    const double h = (mj.Plug().p - goal_plug.p).z();
    Oracle(tip, goal_tip, h, dd, a);
    mj.Step(a);
    contacts += mj.ncon();
    if (++k == kEpisode) {
      state.PauseTiming();
      ++episodes;
      if (std::abs((mj.Plug().p - goal_plug.p).z()) < 0.002) ++inserted;
      env.Reset();
      const TruePoses p = env.Poses();
      goal_tip = p.goal_fingertip;
      goal_plug = p.goal_plug;
      mj.ResetFrom(env, swap);
      k = 0;
      state.ResumeTiming();
    }
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["episodes"] = double(episodes);
  state.counters["inserted"] = episodes ? double(inserted) / episodes : -1;
  state.counters["plug_offset_um"] = offset_um;
  state.counters["contacts/ctrl"] = double(contacts) / std::max<int64_t>(1, state.iterations());
}
BENCHMARK(BM_MuJoCo)->Unit(benchmark::kMillisecond)->MinTime(4.0);

}  // namespace
}  // namespace iwm::sim

BENCHMARK_MAIN();
