// The policy prior alone, registered as "policy": no planning, a = tanh(mu + sigma eps) of
// pi(z) with eps ~ N(0, I) in training and eps = 0 in evaluation (the mean action
// tanh(mu), tdmpc2.md 5 with mpc = false). The agent also acts with it whenever mpc (in
// training) or eval_mpc (in evaluation) is false, so `planner = "policy"` and
// `mpc = false, eval_mpc = false` act the same, draw for draw. No state.
#include <algorithm>

#include "agent/planner.h"
#include "core/rng.h"

namespace iwm::agent {
namespace {

class PolicyPlanner final : public Planner {
 public:
  PolicyPlanner(WorldModel& wm, const AgentConfig& cfg) : wm_(wm), cfg_(cfg) {}

  const char* name() const override { return "policy"; }
  void Resize(int n) override { n_env_ = n; }
  int num_envs() const override { return n_env_; }

  void Plan(const Mat& z, const uint8_t*, bool eval, Rng& rng, float* out) override {
    const int n = static_cast<int>(z.rows()), A = cfg_.action_dim;
    CheckLatents(z, cfg_.latent_dim);
    Resize(n);
    pi_c_.Input(n, cfg_.latent_dim) = z;
    const Mat& po = wm_.pi().Forward(pi_c_);
    eps_.assign(size_t(n) * A, 0.0f);
    if (!eval)
      for (float& e : eps_) e = rng.NormalF();
    wm_.PolicySample(po, eps_.data(), &a_, nullptr);
    std::copy(a_.data(), a_.data() + size_t(n) * A, out);
  }

  double FlopsPerCall(int n) const override { return 2.0 * n * double(wm_.pi().Macs()); }

 private:
  WorldModel& wm_;
  AgentConfig cfg_;
  int n_env_ = 0;
  MlpBlockCache pi_c_;
  std::vector<float> eps_;
  Mat a_;
};

}  // namespace

std::unique_ptr<Planner> NewPolicyPlanner(WorldModel& wm, const AgentConfig& cfg) {
  return std::make_unique<PolicyPlanner>(wm, cfg);
}

}  // namespace iwm::agent
