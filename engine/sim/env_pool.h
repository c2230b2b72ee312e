// EnvPool: N insertion envs (each with its own assembly) stepped in parallel on the
// process thread pool (core/thread_pool.h), with observations and reward terms gathered into
// contiguous batch arrays (row-major, env-major). Env i draws all its randomness from
// Rng(seed).Split(i), and envs never share state, so results are bit-for-bit the same for any
// thread count. An env whose episode ends (time limit, or divergence: NaN, runaway speed,
// penetration over the bound, integrator failure) is reset at once; its last observation is
// kept in final_obs (and, with a camera, its last depth image in camera()->final_depth();
// both zero / invalid depth for a diverged state) and the reason in reasons(). Owner: Lua (via bind) or a test; call from one
// thread. Units SI; the observation layout is InsertionEnv::Observe's (24 values).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "sim/env_view.h"
#include "sim/insertion_env.h"

namespace iwm::sim {

class EnvPool {
 public:
  EnvPool(std::shared_ptr<const SceneConfig> cfg, std::shared_ptr<const RobotSpec> robot,
          const std::vector<std::shared_ptr<const ContactAssembly>>& assemblies, uint64_t seed);
  ~EnvPool();

  int size() const { return static_cast<int>(envs_.size()); }
  InsertionEnv& env(int i);
  const SceneConfig& config() const { return *cfg_; }

  void Reset();  // every env, in parallel

  // What env i's last reset drew from: its random stream and its camera noise stream as they
  // were when the reset began, and the reset distribution it used. A reset depends on
  // nothing else (InsertionEnv::PlaceAt starts from the reset posture whatever came before),
  // so ReplayResets(records) puts every env back at the start of the episode its record
  // began, bit for bit, with the streams where that episode had them: a checkpoint taken
  // when every env has just been reset resumes the run exactly (train.run). Replaying sets
  // each env's reset distribution to the record's (set the current one after). Records of
  // another pool size, or without a camera stream while this pool renders, are a named
  // error before any env changes.
  struct ResetRecord {
    Rng env_rng, camera_rng;
    bool has_camera_rng = false;
    ResetSpec spec;
  };
  const std::vector<ResetRecord>& reset_records() const { return records_; }
  void ReplayResets(const std::vector<ResetRecord>& records);
  // Restarts env i's streams at Rng(seed, stream) (resets, observation noise) and its camera
  // noise stream at a child of it, so an episode seeded by its own indices is the same
  // whichever pool runs it, camera noise included.
  void SeedEnv(int i, uint64_t seed, uint64_t stream);
  // Step and StepTargets before the first Reset are a named error.
  // actions: size() x 6 row-major, each in [-1, 1]; checked before anything moves.
  void Step(const double* actions, size_t count);
  // Absolute fingertip targets (size() x 7: position, quaternion x y z w), for scripted
  // controllers that know the true poses (tests, oracles, demos).
  void StepTargets(const double* targets, size_t count);

  // With a camera, every reset and step also renders each env's wrist depth image (in the
  // same parallel pass) into depth(): size() x (height * width) floats. nullptr removes it.
  void SetCamera(std::shared_ptr<const render::DepthCamera> camera);
  const PoolCamera* camera() const { return camera_.get(); }

  const std::vector<double>& obs() const { return obs_; }  // size() x 24
  const std::vector<double>& final_obs() const { return final_obs_; }
  const BatchTerms& terms() const { return terms_; }
  const std::vector<std::string>& reasons() const { return reasons_; }  // last end reason
  const std::vector<int64_t>& divergences() const { return divergences_; }
  int64_t steps() const { return steps_; }
  // Time spent in step and step_targets, summed over envs (seconds of worker-thread wall
  // time, so with several threads the sum exceeds the elapsed time): physics (integration,
  // terms, observations, resets) and rendering.
  struct Timings {
    double physics_s = 0, render_s = 0;
  };
  Timings timings() const;

 private:
  void AfterStep(int i);
  void ResetEnv(int i);  // records the reset, resets and observes (no rendering)
  std::shared_ptr<const SceneConfig> cfg_;
  std::vector<std::unique_ptr<InsertionEnv>> envs_;
  std::vector<double> obs_, final_obs_;
  BatchTerms terms_;
  std::vector<std::string> reasons_;
  std::vector<int64_t> divergences_;
  std::vector<double> physics_s_, render_s_;  // per env (each written by one worker)
  std::vector<Pose> targets_;
  std::unique_ptr<PoolCamera> camera_;
  std::vector<ResetRecord> records_;
  uint64_t seed_ = 0;
  int64_t steps_ = 0;
  bool was_reset_ = false;
};

}  // namespace iwm::sim
