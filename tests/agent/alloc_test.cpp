// No heap allocation in a warm update of the agent: this binary counts every malloc-family
// call (tests/alloc_counter.h: operator new and Eigen's aligned allocations included) over
// agent updates, depth and blind, episodic (the termination head) and with prior data (the
// behaviour-cloning terms through the encoder), on 1 and 2 threads: the model step's tape and
// its block nodes, the blocks' caches and the policy step keep their buffers; and acting
// (encode + MPPI planning) likewise.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "agent/agent.h"
#include "core/rng.h"
#include "small_config.h"
// Last: its malloc definitions must follow the library headers' declarations.
#include "../alloc_counter.h"  // NOLINT(build/include_order)

namespace {
using namespace iwm::agent;

// Observes `steps` transitions of n envs with random depth, proprio, actions and rewards.
void Feed(Agent& a, iwm::Rng& rng, int steps, bool prior) {
  const AgentConfig& c = a.cfg();
  const int n = 3, S2 = c.image_size * c.image_size;
  std::vector<float> depth(size_t(n) * S2), prop(n * c.prop_dim), act(n * c.action_dim), rew(n),
      term(n, 0.0f);
  std::vector<uint8_t> first(n, 1);
  for (int s = 0; s <= steps; ++s) {
    for (auto& v : depth) v = 0.2f + 0.5f * rng.UniformF();
    for (auto& v : prop) v = rng.NormalF();
    for (auto& v : act) v = 2.0f * rng.UniformF() - 1.0f;
    for (auto& v : rew) v = rng.NormalF();
    a.Observe(depth.data(), prop.data(), n, act.data(), rew.data(),
              c.episodic ? term.data() : nullptr, first.data(), nullptr, prior);
    std::fill(first.begin(), first.end(), 0);
  }
}

TEST(AgentAlloc, WarmUpdatesAllocateNothing) {
  for (int threads : {1, 2}) {
    for (int depth = 0; depth < 2; ++depth) {
      AgentConfig c = TinyAgentConfig(depth == 1);
      c.episodic = depth == 1;
      c.bc_coef = 1.0f;
      c.bc_encoder = true;
      c.threads = threads;
      Agent a(c);
      iwm::Rng rng(7);
      Feed(a, rng, 10, /*prior=*/true);
      Feed(a, rng, 20, false);
      a.Update(3);
      const long before = g_allocs.load();
      const UpdateStats st = a.Update(2);
      const long after = g_allocs.load();
      EXPECT_EQ(after - before, 0)
          << (depth ? "depth" : "blind") << " update, " << threads << " thread(s)";
      EXPECT_TRUE(std::isfinite(st.total_loss));
      EXPECT_GT(st.bc_loss, 0.0f);  // the prior rows were in the batch
      // Acting (encode + MPPI planning) of the same agent, training and evaluation calls.
      const int n = 3, S2 = c.image_size * c.image_size;
      std::vector<float> depth_m(size_t(n) * S2, 0.4f), prop(n * c.prop_dim, 0.1f);
      std::vector<float> act(n * c.action_dim);
      for (int eval = 0; eval < 2; ++eval) {
        a.Act(depth_m.data(), prop.data(), n, eval == 1, act.data());
        const long b0 = g_allocs.load();
        a.Act(depth_m.data(), prop.data(), n, eval == 1, act.data());
        EXPECT_EQ(g_allocs.load() - b0, 0) << (depth ? "depth" : "blind") << " act, eval " << eval
                                           << ", " << threads << " thread(s)";
      }
    }
  }
}

}  // namespace
