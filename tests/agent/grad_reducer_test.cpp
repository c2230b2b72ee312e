// GradientReducer: the update hands each parameter store's whole gradient to the reducer
// between the backward pass and clipping + Adam, once per store per update; an identity
// reducer leaves every bit as without one, and what the reducer writes is what Adam uses.
// (The MPI reducer itself, the mean over ranks, is tested in tests/lua/dist_test.lua under
// mpirun.)
#include "agent/grad_reducer.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "agent/agent.h"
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

namespace {

// A stand-in for two data-parallel copies that saw the same data: sums double, gradients
// average to themselves.
struct Twin : GradientReducer {
  void Reduce(float*, size_t) override {}
  void Sum(double* v, size_t n) override {
    for (size_t i = 0; i < n; ++i) v[i] *= 2;
  }
  int copies() const override { return 2; }
};

AgentConfig Normalised() {
  AgentConfig c = Blind();
  c.obs_norm = true;
  return c;
}

void ExpectSameStats(const Agent& a, const Agent& b, double tol) {
  const auto ma = a.prop_mean(), mb = b.prop_mean(), sa = a.prop_std(), sb = b.prop_std();
  for (size_t j = 0; j < ma.size(); ++j) {
    EXPECT_NEAR(ma[j], mb[j], tol) << "mean " << j;
    EXPECT_NEAR(sa[j], sb[j], tol) << "std " << j;
  }
}

}  // namespace

TEST(GradientReducer, ObsStatsAndQScaleMergeOverCopies) {
  Agent plain(Normalised()), copy(Normalised());
  Twin twin;
  copy.SetReducer(&twin);
  Feed(plain);
  Feed(copy);
  EXPECT_EQ(copy.prop_count(), plain.prop_count()) << "entries count locally until an update";
  plain.Update(2);
  copy.Update(2);
  EXPECT_EQ(copy.prop_count(), 2 * plain.prop_count()) << "the update merged both copies";
  ExpectSameStats(plain, copy, 1e-12);
  // Twins' Q ranges agree, so the scale moves as a single agent's (up to the rounding of
  // the normalised inputs).
  EXPECT_NEAR(copy.updater().scale().value(), plain.updater().scale().value(),
              1e-3 * plain.updater().scale().value());
  Feed(plain);
  Feed(copy);
  EXPECT_EQ(copy.prop_count(), 2 * 101 + 101);
  plain.Update(1);
  copy.Update(1);
  EXPECT_EQ(copy.prop_count(), 4 * 101);
  ExpectSameStats(plain, copy, 1e-12);
}

TEST(GradientReducer, ResumedCopyMergesAsTheUninterruptedOne) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/grad_reducer_resume";
  std::filesystem::remove_all(dir);
  Twin twin;
  Agent a(Normalised());
  a.SetReducer(&twin);
  Feed(a);
  a.Update(1);
  Feed(a);  // pending entries at the save
  a.Save(dir);
  auto b = Agent::Load(dir);
  b->SetReducer(&twin);
  EXPECT_EQ(b->prop_count(), a.prop_count());
  a.Update(2);
  b->Update(2);
  EXPECT_EQ(b->prop_count(), a.prop_count());
  EXPECT_EQ(b->prop_mean(), a.prop_mean());
  EXPECT_EQ(b->prop_std(), a.prop_std());
  EXPECT_EQ(Values(b->model().model()), Values(a.model().model()));
  EXPECT_EQ(b->updater().scale().value(), a.updater().scale().value());
  std::filesystem::remove_all(dir);
}

namespace {
// The other copy of two: its Q range is 5 in every update, and it observed nothing.
struct WideOther : GradientReducer {
  void Reduce(float*, size_t) override {}
  void Sum(double* v, size_t n) override {
    if (n == 1) v[0] += 5.0;
  }
  int copies() const override { return 2; }
};
}  // namespace

TEST(GradientReducer, QScaleStepsWithTheMeanRangeOfTheCopies) {
  Agent plain(Blind()), copy(Blind());
  WideOther other;
  copy.SetReducer(&other);
  Feed(plain);
  Feed(copy);
  plain.Update(1);
  copy.Update(1);
  // The small Q values of a fresh agent clamp its range to 1: plain stays at S = 1, the
  // copy steps towards the mean (1 + 5) / 2 with tau = 0.01.
  ASSERT_EQ(plain.updater().scale().value(), 1.0f);
  EXPECT_FLOAT_EQ(copy.updater().scale().value(), 1.0f + 0.01f * (3.0f - 1.0f));
}
