// No heap allocation in a steady-state forward+backward: this binary counts every malloc
// family call (operator new and Eigen's aligned allocations go through malloc) and runs a
// small TD-MPC2-shaped update (conv encoder, SimNorm, Mlp, Q ensemble with dropout, soft
// cross-entropy, MSE, a frozen-Q policy pass, clipping, Adam, Polyak) and a planning-style
// inference pass, on 1 and 2 threads. After warm-up steps the count must stay at zero.
#include <gtest/gtest.h>

#include "core/rng.h"
#include "core/thread_pool.h"
#include "nn/nn.h"
// Last: its malloc definitions must follow the library headers' declarations.
#include "../alloc_counter.h"  // NOLINT(build/include_order)

namespace iwm::nn {
namespace {

struct Model {
  Rng rng{1};
  Conv2d c1{1, 8, 7, 2, rng}, c2{8, 8, 5, 2, rng}, c3{8, 8, 3, 2, rng}, c4{8, 8, 3, 1, rng};
  Mlp fuse{{512, {64}, 64, Act::kSimNorm}, rng};
  Mlp dyn{{64 + 6, {64}, 64, Act::kSimNorm}, rng};
  Ensemble q{5, {64 + 6, {64, 64}, 101, Act::kNone, 0.01f, true}, rng};
  Ensemble q_target{5, {64 + 6, {64, 64}, 101, Act::kNone, 0.01f, true}, rng};
  Mlp pi{{64, {64}, 12, Act::kNone}, rng};
  ParameterSet model, qset, qtset, piset;
  Adam opt, pi_opt{AdamConfig{0.9f, 0.999f, 1e-5f}};
  Tensor img, img_aug, action, twohot, target_z;
  Rng data{2}, drop{3};

  Model() {
    model.Add(c1, "c1.");
    model.Add(c2, "c2.");
    model.Add(c3, "c3.");
    model.Add(c4, "c4.");
    model.Add(fuse, "fuse.");
    model.Add(dyn, "dyn.");
    model.Add(q, "q.");
    qset.Add(q);
    qtset.Add(q_target);
    piset.Add(pi);
    opt.AddGroup(model, 3e-4f);
    pi_opt.AddGroup(piset, 3e-4f);
    img = Tensor::Image(16, 1, 96, 96);
    for (int64_t i = 0; i < img.size(); ++i) img.at(i) = data.UniformF() - 0.5f;
    action = Tensor(16, 6);
    twohot = Tensor(16, 101);
    target_z = Tensor(16, 64);
    for (int r = 0; r < 16; ++r) {
      twohot(r, r) = 0.4f;
      twohot(r, r + 1) = 0.6f;
      target_z(r, r) = 1.0f;
    }
  }

  void Update(Tape& t) {
    t.Reset();
    ShiftAugment(img, img_aug, 4, data);
    Ctx train{true, &drop, false};
    Var h = Relu(c1.Forward(t.Input(img_aug)));
    h = Relu(c2.Forward(h));
    h = Relu(c3.Forward(h));
    h = c4.Forward(h);
    Var z = fuse.Forward(h);
    Var za = Concat({z, t.Input(action)});
    Var z1 = dyn.Forward(za);
    Var qv = q.Forward(za, train);
    Var logits = Reshape(qv, 16 * 5, 101);
    Var target = t.Input(80, 101);
    for (int r = 0; r < 80; ++r) {
      std::copy(twohot.row(r / 5), twohot.row(r / 5) + 101, t.MutableValue(target).row(r));
    }
    Var loss = Mse(z1, StopGradient(t.Input(target_z))) * 20.0f +
               Mean(SoftCrossEntropy(logits, target)) * 0.1f;
    t.Backward(loss);
    ClipGradNorm(model, 20.0f);
    opt.Step();
    opt.ZeroGrad();
    // Policy pass through a frozen Q.
    t.Reset();
    {
      Var zs = t.Input(target_z);
      Var a = Tanh(SliceCols(pi.Forward(zs), 0, 6));
      Var qa = q.Forward(Concat({zs, a}), Ctx{true, &drop, true});
      Var lp = Scale(Mean(Softmax(q.Member(qa, 0))), -1.0f);
      t.Backward(lp);
    }
    ClipGradNorm(piset, 20.0f);
    pi_opt.Step();
    pi_opt.ZeroGrad();
    PolyakUpdate(qtset, qset, 0.01f);
  }

  void Plan(Tape& t) {
    t.Reset();
    t.SetGradEnabled(false);
    Var z = t.Input(target_z);
    for (int step = 0; step < 3; ++step) {
      Var za = Concat({z, t.Input(action)});
      Var qv = q_target.Forward(za);
      z = dyn.Forward(za);
      (void)qv;
    }
    t.SetGradEnabled(true);
  }
};

void CheckSteadyState(int threads) {
  SetGlobalThreads(threads);
  Model m;
  Tape train, plan;
  for (int i = 0; i < 3; ++i) {
    m.Update(train);
    m.Plan(plan);
  }
  const long before = g_allocs.load();
  for (int i = 0; i < 3; ++i) {
    m.Update(train);
    m.Plan(plan);
  }
  const long after = g_allocs.load();
  EXPECT_EQ(after - before, 0) << "heap allocations in 3 steady-state updates on " << threads
                               << " thread(s)";
}

TEST(NnAlloc, CounterSeesAllocations) {
  const long before = g_allocs.load();
  Tensor t(100, 100);
  EXPECT_GT(g_allocs.load(), before);
}

// Full-size products (Eigen's packing blocks exceed its default 128 KiB stack limit here).
TEST(NnAlloc, LargeLinearForwardBackwardAllocatesNothing) {
  for (int threads : {1, 2}) {
    SetGlobalThreads(threads);
    Rng rng(4);
    Linear a(512, 512, rng), b(512, 512, rng);
    Tensor x(256, 512);
    for (int64_t i = 0; i < x.size(); ++i) x.at(i) = rng.NormalF();
    Tape t;
    auto step = [&] {
      t.Reset();
      Var y = Mish(LayerNormOp(a.Forward(t.Input(x, true)), {}, {}));
      t.Backward(Mean(Square(b.Forward(y))));
    };
    step();
    step();
    const long before = g_allocs.load();
    step();
    step();
    EXPECT_EQ(g_allocs.load() - before, 0) << threads << " thread(s)";
  }
}

TEST(NnAlloc, SteadyStateUpdateAndPlanningAllocateNothingOneThread) { CheckSteadyState(1); }
TEST(NnAlloc, SteadyStateUpdateAndPlanningAllocateNothingTwoThreads) { CheckSteadyState(2); }

}  // namespace
}  // namespace iwm::nn
