// Finite-difference gradient checks of every op and layer, in float32 with central
// differences of step h = 1e-2 on inputs drawn fresh per run from a fixed seed. The loss is
// sum(out * R) for a random R, accumulated in double; the truncation error of the central
// difference is O(h^2) ~ 1e-4 relative and float rounding adds ~1e-7 |L| / h, hence the
// tolerance |analytic - numeric| <= 2e-3 + 2e-2 |numeric|. A wrong factor or a missing
// term in any backward exceeds it by orders of magnitude.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "core/rng.h"
#include "nn/nn.h"

namespace iwm::nn {
namespace {

constexpr float kH = 1e-2f;

// Fills p with values of magnitude in [lo, hi] and random sign (away from ReLU's kink).
void FillAway(Tensor& t, Rng& rng, float lo = 0.1f, float hi = 1.2f, bool positive = false) {
  for (int64_t i = 0; i < t.size(); ++i) {
    const float m = static_cast<float>(rng.Uniform(lo, hi));
    t.at(i) = (positive || rng.Uniform() < 0.5) ? m : -m;
  }
}

Parameter MakeParam(const std::string& name, int64_t rows, int64_t cols, Rng& rng,
                    bool positive = false) {
  Parameter p(name, {rows, cols}, rows, cols);
  FillAway(p.value, rng, 0.1f, 1.2f, positive);
  return p;
}

double Loss(const Tensor& y, const Tensor& r) {
  double s = 0;
  for (int64_t i = 0; i < y.size(); ++i) s += double(y.at(i)) * r.at(i);
  return s;
}

// Checks d sum(f * R) / d p for every parameter p in params; f builds the graph on a tape.
void GradCheck(const std::string& what, const std::vector<Parameter*>& params,
               const std::function<Var(Tape&)>& f) {
  Tape tape;
  Var y = f(tape);
  Rng rng(99);
  Tensor r(y.rows(), y.cols());
  for (int64_t i = 0; i < r.size(); ++i) r.at(i) = static_cast<float>(rng.Uniform(-1, 1));
  for (Parameter* p : params) p->ZeroGrad();
  tape.Backward(y, r);
  int checked = 0;
  for (Parameter* p : params) {
    const Tensor analytic = p->grad;
    for (int64_t i = 0; i < p->value.size(); ++i) {
      const float orig = p->value.at(i);
      p->value.at(i) = orig + kH;
      tape.Reset();
      const double lp = Loss(f(tape).value(), r);
      p->value.at(i) = orig - kH;
      tape.Reset();
      const double lm = Loss(f(tape).value(), r);
      p->value.at(i) = orig;
      const double numeric = (lp - lm) / (2 * kH);
      ASSERT_NEAR(analytic.at(i), numeric, 2e-3 + 2e-2 * std::abs(numeric))
          << what << ": d/d " << p->name << "[" << i << "]";
      ++checked;
    }
  }
  EXPECT_GT(checked, 0) << what;
}

struct NnGradCheck : ::testing::Test {
  Rng rng{static_cast<uint64_t>(::testing::UnitTest::GetInstance()->random_seed()) + 12345};
};

TEST_F(NnGradCheck, Elementwise) {
  Parameter a = MakeParam("a", 3, 5, rng), b = MakeParam("b", 3, 5, rng);
  Parameter row = MakeParam("row", 1, 5, rng), pos = MakeParam("pos", 3, 5, rng, true);
  GradCheck("add", {&a, &b}, [&](Tape& t) { return t.Param(a) + t.Param(b); });
  GradCheck("sub", {&a, &b}, [&](Tape& t) { return t.Param(a) - t.Param(b); });
  GradCheck("mul", {&a, &b}, [&](Tape& t) { return t.Param(a) * t.Param(b); });
  GradCheck("add row", {&a, &row}, [&](Tape& t) { return t.Param(a) + t.Param(row); });
  GradCheck("sub row", {&a, &row}, [&](Tape& t) { return t.Param(a) - t.Param(row); });
  GradCheck("mul row", {&a, &row}, [&](Tape& t) { return t.Param(a) * t.Param(row); });
  GradCheck("mul self", {&a}, [&](Tape& t) {
    Var x = t.Param(a);
    return x * x;
  });
  GradCheck("scale", {&a}, [&](Tape& t) { return Scale(t.Param(a), -1.7f); });
  GradCheck("add_scalar", {&a}, [&](Tape& t) { return AddScalar(t.Param(a), 0.3f); });
  GradCheck("square", {&a}, [&](Tape& t) { return Square(t.Param(a)); });
  GradCheck("relu", {&a}, [&](Tape& t) { return Relu(t.Param(a)); });
  GradCheck("tanh", {&a}, [&](Tape& t) { return Tanh(t.Param(a)); });
  GradCheck("sigmoid", {&a}, [&](Tape& t) { return Sigmoid(t.Param(a)); });
  GradCheck("exp", {&a}, [&](Tape& t) { return Exp(t.Param(a)); });
  GradCheck("log", {&pos}, [&](Tape& t) { return Log(t.Param(pos)); });
  GradCheck("softplus", {&a}, [&](Tape& t) { return Softplus(Scale(t.Param(a), 4.0f)); });
  GradCheck("mish", {&a}, [&](Tape& t) { return Mish(Scale(t.Param(a), 3.0f)); });
}

TEST_F(NnGradCheck, ShapeAndReductions) {
  Parameter a = MakeParam("a", 3, 5, rng), b = MakeParam("b", 3, 2, rng);
  GradCheck("concat", {&a, &b}, [&](Tape& t) {
    return Concat({t.Param(a), t.Param(b), t.Param(a)});
  });
  GradCheck("slice", {&a}, [&](Tape& t) { return SliceCols(t.Param(a), 1, 3); });
  GradCheck("two slices", {&a}, [&](Tape& t) {
    Var x = t.Param(a);
    return SliceCols(x, 0, 2) * SliceCols(x, 3, 2);
  });
  GradCheck("split", {&a}, [&](Tape& t) {
    Var parts[3];
    Split(t.Param(a), {2, 1, 2}, parts);
    return Concat({parts[2] * parts[0], Square(parts[1])});
  });
  Parameter c = MakeParam("c", 2, 5, rng);
  GradCheck("stack_rows", {&a, &c}, [&](Tape& t) {
    Var parts[3] = {t.Param(a), t.Param(c), t.Param(a)};
    return StackRows(parts, 3);
  });
  GradCheck("slice_rows", {&a}, [&](Tape& t) {
    Var x = t.Param(a);
    return SliceRows(x, 0, 2) * SliceRows(x, 1, 2);
  });
  GradCheck("reshape", {&a}, [&](Tape& t) { return Reshape(Square(t.Param(a)), 5, 3); });
  GradCheck("sum", {&a}, [&](Tape& t) { return Sum(Square(t.Param(a))); });
  GradCheck("mean", {&a}, [&](Tape& t) { return Mean(Square(t.Param(a))); });
  GradCheck("sum_rows", {&a}, [&](Tape& t) { return SumRows(Square(t.Param(a))); });
  GradCheck("mean_rows", {&a}, [&](Tape& t) { return MeanRows(Square(t.Param(a))); });
}

TEST_F(NnGradCheck, StopGradientBlocksThePath) {
  Parameter a = MakeParam("a", 2, 3, rng);
  Tape t;
  Var y = Sum(StopGradient(t.Param(a)) * t.Param(a));
  a.ZeroGrad();
  t.Backward(y);
  for (int64_t i = 0; i < a.value.size(); ++i) EXPECT_FLOAT_EQ(a.grad.at(i), a.value.at(i));
}

TEST_F(NnGradCheck, Products) {
  // Linear (an MlpBlockOp of one plain layer): input, weight and bias gradients.
  Parameter x = MakeParam("x", 4, 6, rng);
  for (bool bias : {true, false}) {
    Linear lin(6, 5, rng, LinearInit::kTorchDefault, bias);
    std::vector<Parameter*> ps{&x, &lin.weight()};
    if (bias) ps.push_back(&lin.bias());
    GradCheck(bias ? "linear" : "linear no bias", ps,
              [&](Tape& t) { return lin.Forward(t.Param(x)); });
  }
  // Conv: 2 images 2x9x8, 3 filters 3x3, stride 2 and stride 1.
  Parameter img = MakeParam("img", 2, 2 * 9 * 8, rng);
  for (int stride : {1, 2}) {
    Conv2d conv(2, 3, 3, stride, rng);
    GradCheck("conv2d stride " + std::to_string(stride), {&img, &conv.weight(), &conv.bias()},
              [&](Tape& t) {
                Var shaped = Reshape(t.Param(img), 2, 2 * 9 * 8);
                t.MutableValue(shaped).SetImageShape(2, 9, 8);
                return conv.Forward(shaped);
              });
  }
}

TEST_F(NnGradCheck, NormsSoftmaxLosses) {
  Parameter x = MakeParam("x", 3, 16, rng), g = MakeParam("g", 1, 16, rng);
  Parameter b = MakeParam("b", 1, 16, rng), y = MakeParam("y", 3, 16, rng);
  GradCheck("layer_norm", {&x, &g, &b},
            [&](Tape& t) { return LayerNormOp(t.Param(x), t.Param(g), t.Param(b)); });
  GradCheck("layer_norm groups of 4", {&x, &g, &b},
            [&](Tape& t) { return LayerNormOp(t.Param(x), t.Param(g), t.Param(b), 4); });
  GradCheck("layer_norm no affine", {&x}, [&](Tape& t) { return LayerNormOp(t.Param(x), {}, {}); });
  GradCheck("simnorm", {&x}, [&](Tape& t) { return SimNorm(t.Param(x), 8); });
  GradCheck("softmax", {&x}, [&](Tape& t) { return Softmax(t.Param(x)); });
  GradCheck("log_softmax", {&x}, [&](Tape& t) { return LogSoftmax(t.Param(x)); });
  GradCheck("log_softmax groups", {&x}, [&](Tape& t) { return LogSoftmax(t.Param(x), 4); });
  Tensor target(3, 16);
  for (int r = 0; r < 3; ++r) {  // two-hot rows
    target(r, 2 + 3 * r) = 0.3f;
    target(r, 3 + 3 * r) = 0.7f;
  }
  GradCheck("soft_cross_entropy", {&x},
            [&](Tape& t) { return SoftCrossEntropy(t.Param(x), t.Input(target)); });
  // The world model's reward/value loss: two-hot targets of scalars (the first two rows fall
  // between bins, the last one is clamped to the top bin).
  const TwoHotSpec spec{16, -2.0f, 2.0f};
  const Tensor scalars = Tensor::FromVector(3, 1, {0.3f, -1.7f, 50.0f});
  GradCheck("two_hot_cross_entropy", {&x},
            [&](Tape& t) { return TwoHotCrossEntropy(t.Param(x), t.Input(scalars), spec); });
  GradCheck("two_hot_decode", {&x}, [&](Tape& t) { return TwoHotDecode(t.Param(x), spec); });
  {  // the policy's squashed Gaussian: [a | log sigma] of [mu | x] (A = 8) with fixed noise
    Tensor eps(3, 8);
    Rng e(41);
    for (int64_t i = 0; i < eps.size(); ++i) eps.at(i) = e.NormalF();
    GradCheck("squashed_gaussian", {&x},
              [&](Tape& t) { return SquashedGaussian(t.Param(x), t.Input(eps), -10.0f, 2.0f); });
  }
  {  // the same loss as the dense soft-target cross-entropy of the two-hot encoding
    Tensor dense(3, 16);
    for (int r = 0; r < 3; ++r) TwoHot(spec, scalars(r, 0), dense.row(r));
    Tape t;
    Var a = TwoHotCrossEntropy(t.Param(x), t.Input(scalars), spec);
    Var b = SoftCrossEntropy(t.Param(x), t.Input(dense));
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(a.value()(r, 0), b.value()(r, 0), 1e-5f) << r;
  }
  GradCheck("mse", {&x, &y}, [&](Tape& t) { return Mse(t.Param(x), t.Param(y)); });
  GradCheck("dropout", {&x}, [&](Tape& t) {
    Rng r(5);
    return Dropout(t.Param(x), 0.3f, r);
  });
}

// ---- layers: every parameter of each layer ----
std::vector<Parameter*> All(Module& m) {
  std::vector<Parameter*> out;
  ParameterSet s = m.Parameters();
  for (size_t i = 0; i < s.size(); ++i) out.push_back(&s[i]);
  return out;
}

void Perturb(Module& m, Rng& rng) {
  ParameterSet s = m.Parameters();
  for (size_t i = 0; i < s.size(); ++i) FillAway(s[i].value, rng, 0.05f, 0.6f);
}

TEST_F(NnGradCheck, Layers) {
  Tensor in(3, 6);
  FillAway(in, rng);
  Linear lin(6, 4, rng);
  Perturb(lin, rng);
  GradCheck("Linear", All(lin), [&](Tape& t) { return lin.Forward(t.Input(in)); });

  Mlp mt({6, {8}, 4, Act::kTanh, 0.2f}, rng);
  Perturb(mt, rng);
  GradCheck("Mlp tanh (train, dropout)", All(mt), [&](Tape& t) {
    Rng r(11);
    return mt.Forward(t.Input(in), Ctx{true, &r, false});
  });

  Mlp mlp({6, {8, 8}, 16, Act::kSimNorm, 0.1f}, rng);
  Perturb(mlp, rng);
  GradCheck("Mlp SimNorm", All(mlp), [&](Tape& t) {
    Rng r(12);
    return mlp.Forward(t.Input(in), Ctx{true, &r, false});
  });

  Ensemble ens(3, {6, {8}, 5, Act::kNone, 0.1f}, rng);
  Perturb(ens, rng);
  GradCheck("Ensemble", All(ens), [&](Tape& t) {
    Rng r(13);
    return ens.Forward(t.Input(in), Ctx{true, &r, false});
  });

  LayerNorm ln(6);
  Perturb(ln, rng);
  GradCheck("LayerNorm", All(ln), [&](Tape& t) { return ln.Forward(t.Input(in)); });

  Tensor img = Tensor::Image(2, 2, 11, 10);
  FillAway(img, rng);
  Conv2d conv(2, 3, 5, 2, rng);
  GradCheck("Conv2d", All(conv), [&](Tape& t) { return Tanh(conv.Forward(t.Input(img))); });
}

TEST_F(NnGradCheck, InputGradientsThroughFrozenParameters) {
  // The policy-loss pattern: gradient into the action input through a frozen Q.
  Mlp qnet({6, {8}, 3, Act::kNone}, rng);
  Perturb(qnet, rng);
  Parameter act = MakeParam("act", 3, 6, rng);
  ParameterSet qp = qnet.Parameters();
  const Ctx frozen{false, nullptr, true};
  GradCheck("frozen mlp input grad", {&act},
            [&](Tape& t) { return qnet.Forward(t.Param(act), frozen); });
  qp.ZeroGrad();
  Tape t;
  t.Backward(Sum(qnet.Forward(t.Param(act), frozen)));
  for (size_t i = 0; i < qp.size(); ++i) EXPECT_EQ(qp[i].grad.flat().norm(), 0.0f) << qp.name(i);
  EXPECT_GT(act.grad.flat().norm(), 0.0f);
}

}  // namespace
}  // namespace iwm::nn
