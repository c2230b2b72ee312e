// GradientReducer: the update hands each parameter store's whole gradient to the reducer
// between the backward pass and clipping + Adam, once per store per update; an identity
// reducer leaves every bit as without one, and what the reducer writes is what Adam uses.
// (The MPI reducer itself, the mean over ranks, is tested in tests/lua/dist_test.lua under
// mpirun.)
#include <gtest/gtest.h>

#include <vector>

#include "agent/agent.h"
#include "agent/grad_reducer.h"
#include "agent/point_mass_env.h"
#include "core/rng.h"
#include "small_config.h"

using namespace iwm;
using namespace iwm::agent;

namespace {

// The learning test's small blind agent (tests/agent/small_config.h), acting soon.
AgentConfig Blind() {
  AgentConfig c = SmallLearningConfig(false);
  c.seed_steps = 4;
  return c;
}

// One episode of 100 random transitions.
void Feed(Agent& a) {
  Rng rng(3);
  std::vector<float> prop(PointMassEnv::kPropDim), act(PointMassEnv::kActionDim), rew(1);
  auto draw = [&] {
    for (auto& p : prop) p = rng.UniformF();
    for (auto& x : act) x = 2 * rng.UniformF() - 1;
    rew[0] = rng.UniformF();
  };
  const uint8_t first = 1, later = 0;
  draw();
  a.Observe(nullptr, prop.data(), 1, act.data(), rew.data(), nullptr, &first);
  for (int t = 0; t < 100; ++t) {
    draw();
    a.Observe(nullptr, prop.data(), 1, act.data(), rew.data(), nullptr, &later);
  }
}

struct Recorder : GradientReducer {
  std::vector<size_t> sizes;
  bool zero = false;
  void Reduce(float* grad, size_t n) override {
    sizes.push_back(n);
    if (zero) std::fill(grad, grad + n, 0.0f);
  }
};

std::vector<float> Values(ParamStore& s) { return {s.values().begin(), s.values().end()}; }

}  // namespace

TEST(GradientReducer, CalledPerStoreAndIdentityChangesNothing) {
  Agent plain(Blind()), reduced(Blind());
  Recorder rec;
  reduced.updater().set_reducer(&rec);
  Feed(plain);
  Feed(reduced);
  plain.Update(3);
  reduced.Update(3);
  const size_t model = reduced.model().model().size(), pi = reduced.model().policy().size();
  ASSERT_EQ(rec.sizes.size(), 6u) << "model then policy, each update";
  for (int u = 0; u < 3; ++u) {
    EXPECT_EQ(rec.sizes[2 * u], model);
    EXPECT_EQ(rec.sizes[2 * u + 1], pi);
  }
  EXPECT_EQ(Values(plain.model().model()), Values(reduced.model().model()));
  EXPECT_EQ(Values(plain.model().policy()), Values(reduced.model().policy()));
  EXPECT_EQ(Values(plain.model().target()), Values(reduced.model().target()));
}

TEST(GradientReducer, AdamStepsOnWhatTheReducerWrites) {
  Agent a(Blind());
  Recorder rec;
  rec.zero = true;  // a zero gradient: Adam's moments stay zero and no weight moves
  a.updater().set_reducer(&rec);
  Feed(a);
  const auto model0 = Values(a.model().model()), pi0 = Values(a.model().policy());
  a.Update(2);
  EXPECT_EQ(Values(a.model().model()), model0);
  EXPECT_EQ(Values(a.model().policy()), pi0);
  a.updater().set_reducer(nullptr);
  a.Update(1);
  EXPECT_NE(Values(a.model().model()), model0) << "without the reducer the update moves again";
}
