#include "sim/demo_generator.h"

#include <cmath>

#include "core/error.h"
#include "core/progress.h"
#include "core/thread_pool.h"
#include "sim/insertion_env.h"

namespace iwm::sim {
namespace {

// One attempt; returns an empty matrix when the plug did not come out.
Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> Attempt(InsertionEnv& env, Rng rng) {
  const SceneConfig& c = env.config();
  env.rng() = rng;
  ResetSpec r;
  r.disp_min = r.disp_max = 0.0;  // start inserted
  env.SetReset(r);
  env.Reset();
  const Pose goal_tip = env.GoalFingertip();
  const int lift_steps =
      std::max(1, static_cast<int>(std::lround(c.demo_lift_time / c.control_dt)));
  const int rand_steps =
      std::max(1, static_cast<int>(std::lround(c.demo_random_time / c.control_dt)));
  Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> path(1 + lift_steps + rand_steps, 3);
  int row = 0;
  auto log = [&] { path.row(row++) = (env.Poses().fingertip.p - goal_tip.p).transpose(); };
  log();
  Pose lift = env.Poses().fingertip;
  lift.p.z() += c.demo_lift_factor * env.assembly().disassembly_dist;
  for (int s = 0; s < lift_steps; ++s) {
    const StepTerms& t = env.StepToTarget(lift);
    if (t.done == Done::kDiverged) return {};
    log();
  }
  if (env.terms().height <= env.assembly().disassembly_dist) return {};
  Pose target;
  target.p = goal_tip.p + Eigen::Vector3d(0, 0, 0.05);
  for (int k = 0; k < 3; ++k) target.p(k) += rng.Uniform(-1, 1) * c.demo_random_pos;
  // Hand pointing down with noise: the grasped fingertip orientation perturbed per Euler angle.
  const double rr = rng.Uniform(-1, 1) * c.demo_random_rot;
  const double rp = rng.Uniform(-1, 1) * c.demo_random_rot;
  const double ry = rng.Uniform(-1, 1) * c.demo_random_rot;
  target.q = (QuatFromRpy(rr, rp, ry) * goal_tip.q).normalized();
  for (int s = 0; s < rand_steps; ++s) {
    const StepTerms& t = env.StepToTarget(target);
    if (t.done == Done::kDiverged) return {};
    log();
  }
  return path;
}

}  // namespace

std::shared_ptr<DemoSet> GenerateDemos(std::shared_ptr<const SceneConfig> cfg,
                                       std::shared_ptr<const RobotSpec> robot,
                                       std::shared_ptr<const ContactAssembly> assembly,
                                       const DemoOptions& o) {
  IWM_CHECK(o.count > 0 && o.count <= 100000, "sim.generate_demos: n must be in 1..100000 (got ",
            o.count, ")");
  const int max_attempts = o.max_attempts > 0 ? o.max_attempts : 3 * o.count;
  // Demos use AutoMate's disassembly gains and no episode limit.
  auto demo_cfg = std::make_shared<SceneConfig>(*cfg);
  demo_cfg->kp = cfg->demo_kp;
  demo_cfg->kd = cfg->demo_kd;
  demo_cfg->episode_steps = 1 << 30;
  const int workers = GlobalPool().size();
  std::vector<std::unique_ptr<InsertionEnv>> envs(workers);
  GlobalPool().RunOnEachWorker([&](int w) {
    envs[w] = std::make_unique<InsertionEnv>(demo_cfg, robot, assembly, Rng(o.seed));
  });
  auto out = std::make_shared<DemoSet>();
  out->assembly_id = assembly->id;
  const Rng root(o.seed);
  std::unique_ptr<Progress> progress;
  if (o.progress) progress = std::make_unique<Progress>(o.count, "demos " + assembly->id);
  int attempts = 0;
  const int batch = 2 * workers;
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>> results(batch);
  while (static_cast<int>(out->paths.size()) < o.count && attempts < max_attempts) {
    const int b = std::min(batch, max_attempts - attempts);
    GlobalPool().ParallelFor(b, [&](size_t i, int w) {
      results[i] = Attempt(*envs[w], root.Split(static_cast<uint64_t>(attempts) + i));
    });
    for (int i = 0; i < b && static_cast<int>(out->paths.size()) < o.count; ++i) {
      ++out->attempts;
      if (results[i].rows() == 0) continue;
      // Reverse: assembly order, index 0 far from the socket, last = inserted.
      out->paths.push_back(results[i].colwise().reverse());
    }
    attempts += b;
    if (progress) progress->Update(static_cast<int64_t>(out->paths.size()));
  }
  if (progress) progress->Finish();
  IWM_CHECK(!out->paths.empty(), "sim.generate_demos: no successful disassembly for assembly '",
            assembly->id, "' in ", attempts, " attempts");
  out->length = static_cast<int>(out->paths[0].rows());
  return out;
}

}  // namespace iwm::sim
