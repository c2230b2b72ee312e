#include "sim/env_pool.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "core/thread_pool.h"

namespace iwm::sim {
namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Runs fn(i) for every env on the thread pool with dynamic assignment: each worker takes the
// next env index until none is left. Env steps cost very different amounts (free space vs
// contact, integrator Jacobian refreshes), so the thread pool's static halves leave a thread
// idle (tests/bench/sim_bench BM_PoolBalance: 1.62x vs 1.78x bound for 8 envs on 2 threads).
// Envs share no state and each writes only its own slots, so results do not depend on which
// thread ran which env.
template <typename Fn>
void ForEachEnv(size_t n, const Fn& fn) {
  const size_t workers = std::min<size_t>(n, static_cast<size_t>(GlobalThreads()));
  if (workers <= 1) {
    for (size_t i = 0; i < n; ++i) fn(i);
    return;
  }
  std::atomic<size_t> next{0};
  GlobalPool().ParallelFor(workers, [&](size_t, int) {
    for (size_t i = next.fetch_add(1); i < n; i = next.fetch_add(1)) fn(i);
  });
}

}  // namespace

void BatchTerms::Resize(int n) {
  for (auto& v : values) v.assign(n, 0.0);
  for (auto& v : flags) v.assign(n, 0);
}

void BatchTerms::Set(int i, const StepTerms& t) {
  for (int k = 0; k < kNumStepTerms; ++k) values[k][i] = t.*kStepTerms[k].field;
  for (int k = 0; k < kNumStepFlags; ++k) flags[k][i] = kStepFlags[k].get(t);
}

const std::vector<double>& BatchTerms::value(std::string_view name) const {
  for (int k = 0; k < kNumStepTerms; ++k)
    if (name == kStepTerms[k].name) return values[k];
  Fail("pool terms: no numeric term '", name, "'");
}

const std::vector<uint8_t>& BatchTerms::flag(std::string_view name) const {
  for (int k = 0; k < kNumStepFlags; ++k)
    if (name == kStepFlags[k].name) return flags[k];
  Fail("pool terms: no flag '", name, "'");
}

EnvPool::EnvPool(std::shared_ptr<const SceneConfig> cfg, std::shared_ptr<const RobotSpec> robot,
                 const std::vector<std::shared_ptr<const ContactAssembly>>& assemblies,
                 uint64_t seed)
    : cfg_(std::move(cfg)), seed_(seed) {
  IWM_CHECK(!assemblies.empty(), "sim.pool: assemblies must not be empty");
  const int n = static_cast<int>(assemblies.size());
  const Rng root(seed);
  envs_.resize(n);
  // Building a Simbody system is costly (~ms): build the envs in parallel too.
  GlobalPool().ParallelFor(n, [&](size_t i, int) {
    IWM_CHECK(assemblies[i] != nullptr, "sim.pool: assembly ", i + 1, " is nil");
    envs_[i] = std::make_unique<InsertionEnv>(cfg_, robot, assemblies[i], root.Split(i));
  });
  obs_.assign(static_cast<size_t>(n) * kObsDim, 0.0);
  final_obs_ = obs_;
  terms_.Resize(n);
  reasons_.assign(n, "");
  divergences_.assign(n, 0);
  physics_s_.assign(n, 0.0);
  render_s_.assign(n, 0.0);
  targets_.resize(n);
  records_.resize(n);
}

EnvPool::~EnvPool() = default;

void EnvPool::SetCamera(std::shared_ptr<const render::DepthCamera> camera) {
#ifdef IWM_SIM_HAVE_RENDER
  if (!camera) {
    camera_.reset();
    return;
  }
  std::vector<const InsertionEnv*> envs;
  for (const auto& e : envs_) envs.push_back(e.get());
  camera_ = std::make_unique<PoolCamera>(std::move(camera), envs, seed_);
  GlobalPool().ParallelFor(envs_.size(), [&](size_t i, int) { camera_->Render(i, *envs_[i]); });
#else
  IWM_CHECK(camera == nullptr, "pool:set_camera: built without the render layer");
#endif
}

EnvPool::Timings EnvPool::timings() const {
  Timings t;
  for (double v : physics_s_) t.physics_s += v;
  for (double v : render_s_) t.render_s += v;
  return t;
}

InsertionEnv& EnvPool::env(int i) {
  IWM_CHECK(i >= 0 && i < size(), "sim.pool: env index out of range (got ", i + 1, ", expected 1..",
            size(), ")");
  return *envs_[i];
}

void EnvPool::ResetEnv(int i) {
  InsertionEnv& e = *envs_[i];
  ResetRecord& r = records_[i];
  r.env_rng = e.rng();
  r.has_camera_rng = camera_ != nullptr;
  if (camera_) r.camera_rng = camera_->rng(i);
  r.spec = e.reset_spec();
  e.Reset();
  e.Observe(&obs_[static_cast<size_t>(i) * kObsDim]);
}

void EnvPool::Reset() {
  ForEachEnv(envs_.size(), [&](size_t i) {
    ResetEnv(static_cast<int>(i));
    if (camera_) camera_->Render(static_cast<int>(i), *envs_[i]);
  });
  terms_.Resize(size());
  was_reset_ = true;
}

void EnvPool::ReplayResets(const std::vector<ResetRecord>& records) {
  IWM_CHECK(records.size() == envs_.size(), "pool:replay_resets: ", records.size(),
            " records for a pool of ", size(), " envs (expected one per env)");
  for (size_t i = 0; i < records.size(); ++i)
    IWM_CHECK(records[i].has_camera_rng || !camera_, "pool:replay_resets: record ", i + 1,
              " has no camera stream, but this pool renders (expected the records of a pool "
              "with a camera)");
  // Every record's distribution is checked as env:set_reset checks one before any env changes.
  for (size_t i = 0; i < records.size(); ++i) envs_[i]->CheckReset(records[i].spec);
  for (size_t i = 0; i < records.size(); ++i) {
    envs_[i]->SetReset(records[i].spec);
    envs_[i]->rng() = records[i].env_rng;
    if (camera_) camera_->rng(static_cast<int>(i)) = records[i].camera_rng;
  }
  Reset();
}

void EnvPool::SeedEnv(int i, uint64_t seed, uint64_t stream) {
  InsertionEnv& e = env(i);
  e.rng() = Rng(seed, stream);
  if (camera_) camera_->rng(i) = PoolCamera::NoiseStream(e.rng());
}

void EnvPool::AfterStep(int i) {
  InsertionEnv& e = *envs_[i];
  const StepTerms& t = e.terms();
  terms_.Set(i, t);
  double* o = &obs_[static_cast<size_t>(i) * kObsDim];
  if (t.done == Done::kNone) {
    e.Observe(o);
    return;
  }
  reasons_[i] = t.reason;
  const bool diverged = t.done == Done::kDiverged;
  if (diverged) {
    ++divergences_[i];
    std::fill(o, o + kObsDim, 0.0);
  } else {
    e.Observe(o);
  }
  std::memcpy(&final_obs_[static_cast<size_t>(i) * kObsDim], o, kObsDim * sizeof(double));
  // The ended episode's last image, before the reset replaces the scene (the step's image,
  // rendered after this, is the new episode's first).
  if (camera_) camera_->RenderFinal(i, e, !diverged);
  ResetEnv(i);
}

void EnvPool::Step(const double* actions, size_t count) {
  IWM_CHECK(was_reset_, "pool:step: the pool was never reset (call pool:reset() first)");
  IWM_CHECK(count == static_cast<size_t>(size()) * kActionDim, "pool:step: actions must have ",
            size() * kActionDim, " values (", size(), " envs x 6) (got ", count, ")");
  for (size_t k = 0; k < count; ++k) {
    const double a = actions[k];
    IWM_CHECK(std::isfinite(a), "pool:step: action ", k % kActionDim + 1, " of env ",
              k / kActionDim + 1, " is not finite (got ", a, ")");
    IWM_CHECK(a >= -1.0 && a <= 1.0, "pool:step: action ", k % kActionDim + 1, " of env ",
              k / kActionDim + 1, " is out of range (got ", a, ", expected [-1, 1])");
  }
  ForEachEnv(envs_.size(), [&](size_t i) {
    const auto t0 = Clock::now();
    envs_[i]->Step(actions + i * kActionDim);
    AfterStep(static_cast<int>(i));
    const auto t1 = Clock::now();
    if (camera_) camera_->Render(static_cast<int>(i), *envs_[i]);
    physics_s_[i] += Seconds(t0, t1);
    render_s_[i] += Seconds(t1, Clock::now());
  });
  ++steps_;
}

void EnvPool::StepTargets(const double* t, size_t count) {
  IWM_CHECK(was_reset_, "pool:step_targets: the pool was never reset (call pool:reset() first)");
  IWM_CHECK(count == static_cast<size_t>(size()) * 7, "pool:step_targets: targets must have ",
            size() * 7, " values (", size(), " envs x 7) (got ", count, ")");
  for (int i = 0; i < size(); ++i) {
    const double* x = t + 7 * i;
    for (int k = 0; k < 7; ++k)
      IWM_CHECK(std::isfinite(x[k]), "pool:step_targets: value ", k + 1, " of env ", i + 1,
                " is not finite");
    const Eigen::Quaterniond q(x[6], x[3], x[4], x[5]);
    IWM_CHECK(q.norm() > 1e-6, "pool:step_targets: quaternion of env ", i + 1, " is zero");
    targets_[i] = Pose(Eigen::Vector3d(x[0], x[1], x[2]), q);
  }
  ForEachEnv(envs_.size(), [&](size_t i) {
    const auto t0 = Clock::now();
    envs_[i]->StepToTarget(targets_[i]);
    AfterStep(static_cast<int>(i));
    const auto t1 = Clock::now();
    if (camera_) camera_->Render(static_cast<int>(i), *envs_[i]);
    physics_s_[i] += Seconds(t0, t1);
    render_s_[i] += Seconds(t1, Clock::now());
  });
  ++steps_;
}

}  // namespace iwm::sim
