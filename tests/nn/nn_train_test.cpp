// Learning and determinism: a small Mlp learns a fixed nonlinear regression with Adam to a
// loss a broken optimiser or backward cannot reach; the same seed and thread count give
// bitwise-identical parameters; 1 and 2 threads agree to float rounding.
#include <gtest/gtest.h>

#include <cmath>

#include "core/rng.h"
#include "core/thread_pool.h"
#include "nn/nn.h"

namespace iwm::nn {
namespace {

struct Regression {
  Tensor x{256, 2}, y{256, 1};
  Regression() {
    Rng rng(21);
    for (int r = 0; r < 256; ++r) {
      const float a = rng.UniformF() * 2 - 1, b = rng.UniformF() * 2 - 1;
      x(r, 0) = a;
      x(r, 1) = b;
      y(r, 0) = std::sin(3.0f * a) * b + 0.5f * a * a;
    }
  }
  double Variance() const {
    double m = 0, v = 0;
    for (int r = 0; r < 256; ++r) m += y(r, 0) / 256.0;
    for (int r = 0; r < 256; ++r) v += (y(r, 0) - m) * (y(r, 0) - m) / 256.0;
    return v;
  }
};

// Trains for `steps` Adam steps; returns the final loss.
float Train(Mlp& net, const Regression& data, int steps, float lr) {
  ParameterSet params = net.Parameters();
  Adam opt;
  opt.AddGroup(params, lr);
  Tape t;
  float loss = 0;
  for (int i = 0; i < steps; ++i) {
    t.Reset();
    Var l = Mse(net.Forward(t.Input(data.x)), t.Input(data.y));
    loss = l.value().at(0);
    opt.ZeroGrad();
    t.Backward(l);
    ClipGradNorm(params, 20.0f);
    opt.Step();
  }
  return loss;
}

TEST(NnTrain, MlpLearnsRegression) {
  Regression data;
  Rng rng(5);
  Mlp net({2, {64, 64}, 1, Act::kNone}, rng);
  const double var = data.Variance();
  const float loss = Train(net, data, 600, 3e-3f);
  // Predicting the mean scores `var` (~0.17); a learner that does not follow the gradient
  // stays there. The trained net reaches well under 2% of it.
  EXPECT_LT(loss, 0.02 * var) << "final mse " << loss << " vs variance " << var;
}

TEST(NnTrain, ZeroLearningRateLearnsNothing) {
  Regression data;
  Rng rng(5);
  Mlp net({2, {64, 64}, 1, Act::kNone}, rng);
  const float loss = Train(net, data, 50, 0.0f);
  EXPECT_GT(loss, 0.5 * data.Variance());
}

TEST(NnTrain, SameSeedAndThreadsIsBitwiseRepeatable) {
  for (int threads : {1, 2}) {
    SetGlobalThreads(threads);
    Regression data;
    std::vector<float> first;
    for (int run = 0; run < 2; ++run) {
      Rng rng(8);
      Mlp net({2, {256, 256}, 1, Act::kNone, 0.1f}, rng);
      ParameterSet params = net.Parameters();
      Adam opt;
      opt.AddGroup(params, 1e-3f);
      Tape t;
      Rng drop(9);
      Tensor big(512, 2);
      for (int64_t i = 0; i < big.size(); ++i) big.at(i) = data.x.at(i % data.x.size());
      for (int i = 0; i < 5; ++i) {
        t.Reset();
        Var l = Mean(Square(net.Forward(t.Input(big), Ctx{true, &drop, false})));
        opt.ZeroGrad();
        t.Backward(l);
        opt.Step();
      }
      std::vector<float> all;
      for (size_t k = 0; k < params.size(); ++k) {
        auto v = params[k].value.ToVector();
        all.insert(all.end(), v.begin(), v.end());
      }
      if (run == 0) {
        first = all;
      } else {
        ASSERT_EQ(first.size(), all.size());
        for (size_t k = 0; k < all.size(); ++k) {
          ASSERT_EQ(first[k], all[k]) << "element " << k << " on " << threads << " thread(s)";
        }
      }
    }
  }
}

TEST(NnTrain, OneAndTwoThreadsAgree) {
  Rng rng(10);
  Tensor x(520, 96);  // 520 x 5*128 layer norms exceed the row-split threshold
  for (int64_t i = 0; i < x.size(); ++i) x.at(i) = rng.NormalF();
  Tensor img = Tensor::Image(12, 1, 40, 40);
  for (int64_t i = 0; i < img.size(); ++i) img.at(i) = rng.NormalF();
  std::vector<std::vector<float>> outs;
  for (int threads : {1, 2, 2}) {
    SetGlobalThreads(threads);
    Rng init(11);
    Ensemble ens(5, {96, {128}, 32, Act::kSimNorm}, init);
    Conv2d conv(1, 8, 5, 2, init);
    ParameterSet ps = ens.Parameters();
    ps.Add(conv, "conv.");
    ps.ZeroGrad();
    Tape t;
    Var loss = Mean(Square(ens.Forward(t.Input(x)))) + Mean(Square(conv.Forward(t.Input(img))));
    t.Backward(loss);
    std::vector<float> all;
    for (size_t k = 0; k < ps.size(); ++k) {
      auto g = ps[k].grad.ToVector();
      all.insert(all.end(), g.begin(), g.end());
    }
    outs.push_back(all);
  }
  ASSERT_EQ(outs[0].size(), outs[1].size());
  EXPECT_EQ(outs[1], outs[2]) << "two runs on 2 threads differ";
  double err = 0, scale = 0;
  for (size_t k = 0; k < outs[0].size(); ++k) {
    err = std::max(err, double(std::abs(outs[0][k] - outs[1][k])));
    scale = std::max(scale, double(std::abs(outs[0][k])));
  }
  EXPECT_LE(err, 1e-5 * scale);
  SetGlobalThreads(1);
}

// nn::Adam steps through AdamStep, the world model's Adam driver: one pass over the moments
// split over the pool. Parameters spanning several parts (a 300 x 300 weight, two groups at
// their own rates) get the same bits on 1 and 2 threads, and the bits of the kernel run
// serially element by element.
TEST(NnTrain, AdamIsTheKernelOnAnyThreadCount) {
  std::vector<std::vector<float>> outs;
  for (int threads : {1, 2}) {
    SetGlobalThreads(threads);
    Rng rng(12);
    Linear a(300, 300, rng), b(7, 5, rng);
    Adam opt;
    opt.AddGroup(a.Parameters("a."), 1e-2f);
    opt.AddGroup(b.Parameters("b."), 3e-3f);
    ParameterSet all = a.Parameters("a.");
    all.Add(b, "b.");
    std::vector<float> ref;  // the kernel, serially, from the same start
    AdamMoments mo;
    for (size_t k = 0; k < all.size(); ++k) {
      auto v = all[k].value.ToVector();
      ref.insert(ref.end(), v.begin(), v.end());
    }
    mo.Resize(ref.size());
    for (int step = 1; step <= 3; ++step) {
      size_t at = 0;
      const AdamStepScale s(0.9f, 0.999f, 1e-8f, step);
      for (size_t k = 0; k < all.size(); ++k) {
        for (int64_t i = 0; i < all[k].grad.size(); ++i) all[k].grad.at(i) = rng.NormalF();
        const float lr = k < 2 ? 1e-2f : 3e-3f;
        AdamUpdate(s, lr, 1.0f, all[k].grad.data(), mo.m.data() + at, mo.v.data() + at,
                   ref.data() + at, 0, all[k].grad.size());
        at += size_t(all[k].grad.size());
      }
      opt.Step();
    }
    std::vector<float> got;
    for (size_t k = 0; k < all.size(); ++k) {
      auto v = all[k].value.ToVector();
      got.insert(got.end(), v.begin(), v.end());
    }
    ASSERT_EQ(got, ref) << threads << " thread(s)";
    outs.push_back(got);
  }
  EXPECT_EQ(outs[0], outs[1]);
  SetGlobalThreads(1);
}

}  // namespace
}  // namespace iwm::nn
