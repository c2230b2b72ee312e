// Values, contracts and error messages of the nn layer: tensors (and views), tape reuse and inference
// mode, op values against hand computations, layer conventions (init, names, shapes,
// ensemble = K Mlps, a ParamStore's Parameter views, the MlpBlock tape op), Adam against the PyTorch update rule, clipping, Polyak, checkpoints
// (round trip and exact mismatch messages), dropout and shift augmentation.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <functional>

#include "core/rng.h"
#include "core/safetensors.h"
#include "nn/nn.h"

namespace iwm::nn {
namespace {

std::string TmpPath(const std::string& name) {
  std::filesystem::create_directories(IWM_TEST_TMP);
  return std::string(IWM_TEST_TMP) + "/" + name;
}

// Expects f to throw an iwm::Error whose message contains pattern.
void ExpectError(const std::function<void()>& f, const std::string& pattern) {
  try {
    f();
    ADD_FAILURE() << "expected an error containing: " << pattern;
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find(pattern), std::string::npos) << e.what();
  }
}

TEST(NnTensor, ResizeWithinCapacityKeepsStorage) {
  Tensor t(10, 10);
  const float* p = t.data();
  t.Resize(5, 20);
  EXPECT_EQ(t.data(), p);
  t.Resize(2, 3);
  EXPECT_EQ(t.data(), p);
  t.Resize(11, 10);
  EXPECT_EQ(t.size(), 110);
  t.ResizeImage(2, 1, 4, 4);
  EXPECT_TRUE(t.is_image());
  EXPECT_EQ(t.ShapeString(), "[2, 1x4x4]");
  ExpectError([&] { t.SetImageShape(3, 4, 4); }, "does not match 16 columns");
  ExpectError([&] { Tensor::FromVector(2, 2, {1, 2, 3}); }, "3 values do not fill a 2 x 2");
}

TEST(NnTensor, ViewsWriteThroughAndNeverGrow) {
  std::vector<float> mem(12, 1.0f);
  Tensor v = Tensor::View(mem.data(), 3, 4);
  EXPECT_TRUE(v.is_view());
  EXPECT_EQ(v.data(), mem.data());
  v.Fill(2.0f);
  EXPECT_EQ(mem[11], 2.0f);
  v = Tensor::FromVector(2, 2, {5, 6, 7, 8});  // assigning writes into the viewed memory
  EXPECT_TRUE(v.is_view());
  EXPECT_EQ(mem[3], 8.0f);
  v.Resize(3, 4);
  ExpectError([&] { v.Resize(4, 4); }, "a view of 12 floats cannot grow to 16");
  ExpectError([&] { v = Tensor(5, 5); }, "cannot grow to 25");
  Tensor c = v;  // a copy owns its memory
  EXPECT_FALSE(c.is_view());
  c.Fill(9.0f);
  EXPECT_EQ(mem[0], 5.0f);
  Tensor m = std::move(v);  // a moved view stays a view
  EXPECT_TRUE(m.is_view());
  EXPECT_EQ(m.data(), mem.data());
}

// A block of NormedLinear(in, 16) + Mish and Linear(16, out) on its own store, initialised.
void TwoLayerBlock(ParamStore* store, MlpBlock* block, const char* prefix, int in, int out,
                   Rng& rng) {
  block->Create(store, prefix, {{in, 16, true, Act::kMish}, {16, out, false, Act::kNone}}, 8);
  store->Allocate();
  block->Init(rng, false);
}

// A ParamStore's parameters are views: the tape reads the store's values and adds into its
// gradients, and an MlpBlock run through MlpBlockOp gives the block's own outputs and
// gradients, bit for bit.
TEST(NnLayers, StoreParametersAreViewsAndTheBlockOpIsTheBlock) {
  ParamStore store;
  MlpBlock block;
  Rng rng(21);
  TwoLayerBlock(&store, &block, "head.", 10, 3, rng);
  ParameterSet ps = store.Parameters("m.");
  ASSERT_EQ(ps.size(), 6u);
  EXPECT_EQ(ps.name(0), "m.head.0.weight");
  EXPECT_EQ(ps[0].value.data(), store.Value(0));
  EXPECT_EQ(ps[0].value.rows(), 16);
  EXPECT_EQ(ps[1].value.rows(), 1);  // a bias [16] is 1 x 16
  EXPECT_EQ(ps[1].value.cols(), 16);
  Tensor x(5, 10), seed(5, 3);
  Rng d(22);
  for (int64_t i = 0; i < x.size(); ++i) x.at(i) = d.NormalF();
  for (int64_t i = 0; i < seed.size(); ++i) seed.at(i) = d.NormalF();
  // The block by hand.
  MlpBlockCache c;
  c.Input(5, 10) = x.map();
  const Mat y = block.Forward(c);
  Mat dx(5, 10);
  block.Backward(c, seed.map(), true, dx.data(), 10);
  const std::vector<float> g_hand(store.grads().begin(), store.grads().end());
  store.ZeroGrad();
  // The block on the tape.
  Tape t;
  Var xin = t.Input(x, true);
  Var out = MlpBlockOp(block, xin, /*param_grads=*/true);
  t.Backward(out, seed);
  for (int64_t i = 0; i < y.size(); ++i) ASSERT_EQ(out.value().at(i), y.data()[i]);
  for (int64_t i = 0; i < dx.size(); ++i) ASSERT_EQ(t.Grad(xin).at(i), dx.data()[i]);
  for (size_t i = 0; i < g_hand.size(); ++i) ASSERT_EQ(store.grads()[i], g_hand[i]);
  // Without parameter gradients only the input's.
  store.ZeroGrad();
  t.Reset();
  xin = t.Input(x, true);
  t.Backward(MlpBlockOp(block, xin, false), seed);
  EXPECT_EQ(t.Grad(xin).at(0), dx(0, 0));
  for (float g : store.grads()) ASSERT_EQ(g, 0.0f);
  // The tape reads the store through its views: an op on layer 0's weight and bias adds its
  // gradient into the store.
  t.Reset();
  t.Backward(Sum(Mul(t.Param(store.param(0)), t.Param(store.param(0)))) +
             Sum(t.Param(store.param(1))));
  EXPECT_EQ(store.Grad(0)[0], 2.0f * store.Value(0)[0]);
  EXPECT_EQ(store.Grad(1)[0], 1.0f);
  store.ZeroGrad();
  // Adam over the views steps the store.
  Adam adam;
  adam.AddGroup(ps, 0.1f);
  const float before = store.Value(0)[0];
  store.grads()[0] = 1.0f;
  adam.Step();
  EXPECT_NEAR(store.Value(0)[0], before - 0.1f, 1e-6f);
}

// A block on [z, a] with z a constant (the policy step's sg[z]): its backward forms only a's
// columns of the input gradient, each the same as in the full one; z's columns are zero.
TEST(NnLayers, BlockOpFormsOnlyTheLiveInputColumns) {
  ParamStore store;
  MlpBlock block;
  Rng rng(31);
  TwoLayerBlock(&store, &block, "", 12, 5, rng);
  Tensor z(6, 9), a(6, 3), seed(6, 5);
  for (Tensor* m : {&z, &a, &seed})
    for (int64_t i = 0; i < m->size(); ++i) m->at(i) = rng.NormalF();
  Tensor full_grad;
  for (bool z_grad : {true, false}) {
    Tape t;
    Var zv = t.Input(z, z_grad), av = t.Input(a, true);
    Var x = Concat({zv, av});
    t.Backward(MlpBlockOp(block, x, false), seed);
    if (z_grad) {
      full_grad = t.Grad(x);
      continue;
    }
    for (int64_t r = 0; r < 6; ++r) {
      for (int64_t c = 0; c < 12; ++c)
        ASSERT_EQ(t.Grad(x)(r, c), c < 9 ? 0.0f : full_grad(r, c)) << r << " " << c;
      for (int64_t c = 0; c < 3; ++c) ASSERT_EQ(t.Grad(av)(r, c), full_grad(r, 9 + c));
    }
  }
}

// The two-hot read-out of the reward and Q heads on the tape is DecodeRows, row for row.
TEST(NnOps, TwoHotDecodeIsTheKernel) {
  const TwoHotSpec spec{11, -3.0f, 3.0f};
  Rng rng(32);
  Tensor logits(4, 11);
  for (int64_t i = 0; i < logits.size(); ++i) logits.at(i) = 2.0f * rng.NormalF();
  std::vector<float> q(4);
  DecodeRows(spec, logits.data(), 4, q.data());
  Tape t;
  Var y = TwoHotDecode(t.Input(logits), spec);
  ASSERT_EQ(y.cols(), 1);
  for (int r = 0; r < 4; ++r) EXPECT_EQ(y.value()(r, 0), q[r]) << r;
  ExpectError([&] { TwoHotDecode(t.Input(Tensor(2, 10)), spec); },
              "nn.two_hot_decode: logits have 10 columns (expected 11 bins)");
}

TEST(NnTape, ReuseInferenceAndErrors) {
  Rng rng(1);
  Linear lin(4, 3, rng);
  Tensor x(2, 4);
  x.Fill(0.5f);
  Tape t;
  Var y = lin.Forward(t.Input(x));
  const Tensor first = y.value();
  const size_t nodes = t.num_nodes();
  t.Reset();
  Var y2 = lin.Forward(t.Input(x));
  EXPECT_EQ(t.num_nodes(), nodes);
  for (int64_t i = 0; i < first.size(); ++i) EXPECT_EQ(first.at(i), y2.value().at(i));
  // Inference mode records no gradient path.
  t.Reset();
  t.SetGradEnabled(false);
  Var y3 = lin.Forward(t.Input(x));
  EXPECT_FALSE(y3.requires_grad());
  t.SetGradEnabled(true);
  // Stale and foreign vars, bad shapes, non-scalar loss.
  Tape other;
  Var foreign = other.Input(x);
  ExpectError([&] { Add(y3, foreign); }, "another tape");
  t.Reset();
  ExpectError([&] { Relu(y3); }, "stale input");
  Var a = t.Input(Tensor(2, 4)), b = t.Input(Tensor(3, 4));
  ExpectError([&] { Add(a, b); }, "nn.add: shapes [2, 4] and [3, 4] differ");
  ExpectError([&] { lin.Forward(b.valid() ? t.Input(Tensor(2, 5)) : b); },
              "input has 5 features (expected 4");
  ExpectError([&] { t.Backward(a); }, "loss must be 1 x 1");
  Var parts[2];
  ExpectError([&] { Split(a, {1, 2}, parts); }, "nn.split: widths sum to 3 (expected 4 columns)");
  ExpectError([&] { SimNorm(t.Input(Tensor(2, 12)), 8); }, "do not split into groups of 8");
  ExpectError([&] { Conv2d(1, 2, 3, 1, rng).Forward(a); }, "(expected an image batch with 1");
  ExpectError(
      [&] {
        CheckFinite(Tensor::FromVector(1, 2, {1.0f, NAN}), "nn.input");
      },
      "nn.input: non-finite value nan at row 1, col 2");
}

TEST(NnOps, ValuesMatchHandComputation) {
  Tape t;
  Var x = t.Input(Tensor::FromVector(1, 4, {-1.0f, 0.0f, 1.0f, 30.0f}));
  EXPECT_NEAR(Mish(x).value().at(0), -1.0f * std::tanh(std::log1p(std::exp(-1.0f))), 1e-6);
  EXPECT_FLOAT_EQ(Mish(x).value().at(3), 30.0f);
  EXPECT_NEAR(Softplus(x).value().at(2), std::log1p(std::exp(1.0f)), 1e-6);
  EXPECT_FLOAT_EQ(Softplus(x).value().at(3), 30.0f);
  Var s = SimNorm(t.Input(Tensor::FromVector(1, 16, std::vector<float>(16, 2.0f))), 8);
  for (int i = 0; i < 16; ++i) EXPECT_FLOAT_EQ(s.value().at(i), 0.125f);
  // Layer norm: mean 0, variance 1 (biased, eps 1e-5) per row.
  Var ln = LayerNormOp(t.Input(Tensor::FromVector(1, 4, {1, 2, 3, 4})), {}, {});
  const float rstd = 1.0f / std::sqrt(1.25f + 1e-5f);
  EXPECT_NEAR(ln.value().at(0), -1.5f * rstd, 1e-6);
  // Soft cross-entropy of uniform logits against a two-hot target is log(C).
  Tensor tgt(1, 5);
  tgt(0, 1) = 0.25f;
  tgt(0, 2) = 0.75f;
  Var ce = SoftCrossEntropy(t.Input(Tensor(1, 5)), t.Input(tgt));
  EXPECT_NEAR(ce.value().at(0), std::log(5.0f), 1e-6);
  // Conv2d with a 1x1 kernel of weight 2 and bias 1 on a 1x2x3 image.
  Tensor img = Tensor::FromVector(1, 6, {1, 2, 3, 4, 5, 6});
  img.SetImageShape(1, 2, 3);
  Rng rng(1);
  Conv2d conv(1, 1, 1, 2, rng);
  conv.weight().value.at(0) = 2.0f;
  conv.bias().value.at(0) = 1.0f;
  Var c = conv.Forward(t.Input(img));
  EXPECT_EQ(c.value().ShapeString(), "[1, 1x1x2]");
  EXPECT_FLOAT_EQ(c.value().at(0), 3.0f);
  EXPECT_FLOAT_EQ(c.value().at(1), 7.0f);
}

TEST(NnOps, StackAndSliceRows) {
  Tape t;
  Var a = t.Input(Tensor::FromVector(2, 2, {1, 2, 3, 4}));
  Var b = t.Input(Tensor::FromVector(1, 2, {5, 6}));
  Var parts[2] = {a, b};
  Var s = StackRows(parts, 2);
  EXPECT_EQ(s.value().ToVector(), (std::vector<float>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(SliceRows(s, 1, 2).value().ToVector(), (std::vector<float>{3, 4, 5, 6}));
  Var c = t.Input(Tensor(1, 3));
  Var bad[2] = {a, c};
  ExpectError([&] { StackRows(bad, 2); }, "nn.stack_rows: input 2 has 3 columns (expected 2)");
  ExpectError([&] { SliceRows(s, 2, 2); }, "nn.slice_rows: rows [2, 4) out of range");
}

TEST(NnOps, FusedConvReluEqualsConvThenRelu) {
  Rng rng(12);
  Tensor img = Tensor::Image(3, 2, 13, 12);
  for (int64_t i = 0; i < img.size(); ++i) img.at(i) = rng.NormalF();
  Conv2d fused(2, 4, 3, 2, rng, Act::kRelu);
  Conv2d plain(2, 4, 3, 2, rng);
  plain.weight().value = fused.weight().value;
  plain.bias().value = fused.bias().value;
  Tensor seed(3, 4 * 6 * 5);
  for (int64_t i = 0; i < seed.size(); ++i) seed.at(i) = rng.NormalF();
  Tape t;
  Var xa = t.Input(img, true), xb = t.Input(img, true);
  Var a = fused.Forward(xa), b = Relu(plain.Forward(xb));
  Tensor seed2(3, 240);
  seed2.map().leftCols(120) = seed.map();
  seed2.map().rightCols(120) = seed.map();
  t.Backward(Concat({a, b}), seed2);
  for (int64_t i = 0; i < a.value().size(); ++i) ASSERT_FLOAT_EQ(a.value().at(i), b.value().at(i));
  for (int64_t i = 0; i < img.size(); ++i) ASSERT_NEAR(t.Grad(xa).at(i), t.Grad(xb).at(i), 1e-6);
  for (int64_t i = 0; i < fused.weight().grad.size(); ++i)
    ASSERT_NEAR(fused.weight().grad.at(i), plain.weight().grad.at(i), 1e-5);
}

TEST(NnOps, DropoutIsInvertedAndSeeded) {
  Tape t;
  Tensor ones(200, 100);
  ones.Fill(1.0f);
  Rng r1(3), r2(3);
  Var a = Dropout(t.Input(ones), 0.25f, r1);
  Var b = Dropout(t.Input(ones), 0.25f, r2);
  int zeros = 0;
  double sum = 0;
  for (int64_t i = 0; i < a.value().size(); ++i) {
    EXPECT_EQ(a.value().at(i), b.value().at(i));
    zeros += a.value().at(i) == 0.0f;
    sum += a.value().at(i);
  }
  EXPECT_NEAR(zeros / 20000.0, 0.25, 0.02);
  EXPECT_NEAR(sum / 20000.0, 1.0, 0.03);
  const float kept = *std::max_element(a.value().data(), a.value().data() + 20000);
  EXPECT_FLOAT_EQ(kept, 1.0f / 0.75f);
}

TEST(NnOps, ShiftAugmentReplicatesEdges) {
  Tensor img = Tensor::Image(50, 1, 5, 5);
  for (int64_t s = 0; s < 50; ++s)
    for (int i = 0; i < 25; ++i) img(s, i) = static_cast<float>(i);
  Tensor out;
  Rng rng(4);
  ShiftAugment(img, out, 0, rng);
  for (int64_t i = 0; i < img.size(); ++i) ASSERT_EQ(out.at(i), img.at(i));
  ShiftAugment(img, out, 2, rng);
  int shifted = 0;
  for (int64_t s = 0; s < 50; ++s) {
    // Every output pixel is an input pixel at a clamped offset (dx, dy) in [-2, 2].
    bool found = false;
    for (int dy = -2; dy <= 2 && !found; ++dy) {
      for (int dx = -2; dx <= 2 && !found; ++dx) {
        bool all = true;
        for (int y = 0; y < 5 && all; ++y)
          for (int x = 0; x < 5 && all; ++x)
            all = out(s, y * 5 + x) ==
                  img(s, std::clamp(y + dy, 0, 4) * 5 + std::clamp(x + dx, 0, 4));
        found = all;
        shifted += all && (dx != 0 || dy != 0);
      }
    }
    EXPECT_TRUE(found) << "sample " << s;
  }
  EXPECT_GT(shifted, 30);
}

TEST(NnLayers, InitNamesAndShapes) {
  Rng rng(5);
  Linear lin(512, 256, rng);
  double m = 0, v = 0;
  for (int64_t i = 0; i < lin.weight().value.size(); ++i) m += lin.weight().value.at(i);
  m /= lin.weight().value.size();
  for (int64_t i = 0; i < lin.weight().value.size(); ++i)
    v += std::pow(lin.weight().value.at(i) - m, 2);
  EXPECT_NEAR(std::sqrt(v / lin.weight().value.size()), 0.02, 0.001);
  EXPECT_EQ(lin.bias().value.flat().norm(), 0.0f);
  Conv2d conv(32, 32, 3, 1, rng);
  EXPECT_LE(conv.weight().value.flat().cwiseAbs().maxCoeff(), 1.0f / std::sqrt(288.0f));
  EXPECT_EQ(conv.weight().shape, (std::vector<int64_t>{32, 32, 3, 3}));
  Mlp q({518, {512, 512}, 101, Act::kNone, 0.01f, true}, rng);
  ParameterSet ps = q.Parameters("q.");
  std::vector<std::string> names;
  for (size_t i = 0; i < ps.size(); ++i) names.push_back(ps.name(i));
  EXPECT_EQ(names, (std::vector<std::string>{
                       "q.0.weight", "q.0.bias", "q.0.ln.weight", "q.0.ln.bias", "q.1.weight",
                       "q.1.bias", "q.1.ln.weight", "q.1.ln.bias", "q.2.weight", "q.2.bias"}));
  EXPECT_EQ(ps.Find("q.2.weight")->value.flat().norm(), 0.0f);  // zero-init head
  EXPECT_EQ(q.NumParameters(), 518 * 512 + 512 + 1024 + 512 * 512 + 512 + 1024 + 512 * 101 + 101);
  Ensemble ens(5, {518, {512, 512}, 101, Act::kNone, 0.01f, true}, rng);
  EXPECT_EQ(ens.Parameters().Find("0.weight")->shape, (std::vector<int64_t>{5, 512, 518}));
  EXPECT_EQ(ens.NumParameters(), 5 * q.NumParameters());
}

TEST(NnLayers, EnsembleEqualsItsMembers) {
  Rng rng(6);
  MlpConfig cfg{10, {16, 16}, 24, Act::kSimNorm};
  Ensemble ens(4, cfg, rng);
  Tensor x(7, 10);
  Rng d(7);
  for (int64_t i = 0; i < x.size(); ++i) x.at(i) = d.NormalF();
  Tape t;
  Var y = ens.Forward(t.Input(x));
  for (int k = 0; k < 4; ++k) {
    Rng member_rng = rng.Split(k);
    Mlp m(cfg, member_rng);
    Var ym = m.Forward(t.Input(x));
    Var yk = ens.Member(y, k);
    for (int64_t i = 0; i < ym.value().size(); ++i) {
      ASSERT_NEAR(yk.value().at(i), ym.value().at(i), 1e-6) << "member " << k;
    }
  }
}

TEST(NnLayers, EnsembleMembersGetIndependentDropoutMasksAndCanBeFrozen) {
  Rng rng(13);
  MlpConfig cfg{6, {32}, 4, Act::kNone, 0.5f};
  Ensemble ens(3, cfg, rng);
  // Make the members identical, so only their dropout masks can tell them apart.
  ParameterSet stacked = ens.Parameters();
  for (size_t i = 0; i < stacked.size(); ++i) {
    Parameter* p = &stacked[i];
    const int64_t block = p->value.size() / 3;
    for (int k = 1; k < 3; ++k)
      std::copy(p->value.data(), p->value.data() + block, p->value.data() + k * block);
  }
  Tensor x(8, 6);
  for (int64_t i = 0; i < x.size(); ++i) x.at(i) = rng.NormalF();
  Tape t;
  Var eval = ens.Forward(t.Input(x));
  Rng drop(14);
  Var train = ens.Forward(t.Input(x), Ctx{true, &drop, false});
  double eval_diff = 0, train_diff = 0;
  for (int64_t i = 0; i < 8 * 4; ++i) {
    eval_diff += std::abs(ens.Member(eval, 0).value().at(i) - ens.Member(eval, 1).value().at(i));
    train_diff += std::abs(ens.Member(train, 0).value().at(i) - ens.Member(train, 1).value().at(i));
  }
  EXPECT_LT(eval_diff, 1e-5);
  EXPECT_GT(train_diff, 0.1);
  // Frozen through Ctx: input gradients flow, parameter gradients stay zero.
  ParameterSet ps = ens.Parameters();
  ps.ZeroGrad();
  t.Reset();
  Var in = t.Input(x, true);
  t.Backward(Sum(ens.Forward(in, Ctx{true, &drop, true})));
  for (size_t i = 0; i < ps.size(); ++i) EXPECT_EQ(ps[i].grad.flat().norm(), 0.0f) << ps.name(i);
  EXPECT_GT(t.Grad(in).flat().norm(), 0.0f);
}

TEST(NnOptim, AdamMatchesTheTorchRule) {
  Parameter p("p", {3}, 1, 3);
  p.value = Tensor::FromVector(1, 3, {1.0f, -2.0f, 0.5f});
  ParameterSet ps;
  ps.Add(p, "p");
  Adam opt(AdamConfig{0.9f, 0.999f, 1e-8f});
  opt.AddGroup(ps, 0.1f);
  const double g[2][3] = {{0.5, -1.0, 2.0}, {-0.25, 0.5, 1.0}};
  double val[3] = {1.0, -2.0, 0.5}, m[3] = {0, 0, 0}, v[3] = {0, 0, 0};
  for (int step = 1; step <= 2; ++step) {
    for (int i = 0; i < 3; ++i) {
      p.grad.at(i) = static_cast<float>(g[step - 1][i]);
      m[i] = 0.9 * m[i] + 0.1 * g[step - 1][i];
      v[i] = 0.999 * v[i] + 0.001 * g[step - 1][i] * g[step - 1][i];
      const double denom = std::sqrt(v[i]) / std::sqrt(1 - std::pow(0.999, step)) + 1e-8;
      val[i] -= 0.1 / (1 - std::pow(0.9, step)) * m[i] / denom;
    }
    opt.Step();
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(p.value.at(i), val[i], 1e-6);
  }
  p.grad.at(0) = NAN;
  ExpectError([&] { opt.Step(); }, "nn.adam: non-finite gradient in 'p'");
  EXPECT_NEAR(p.value.at(1), val[1], 1e-6);  // unchanged
  ExpectError([&] { opt.AddGroup(ps, 0.1f); }, "already in a group (as ");
}

TEST(NnOptim, ClipAndPolyak) {
  Parameter a("a", {2}, 1, 2), b("b", {2}, 1, 2);
  a.grad = Tensor::FromVector(1, 2, {3.0f, 0.0f});
  b.grad = Tensor::FromVector(1, 2, {0.0f, 4.0f});
  ParameterSet ps;
  ps.Add(a, "a");
  ps.Add(b, "b");
  EXPECT_FLOAT_EQ(ClipGradNorm(ps, 1.0f), 5.0f);
  EXPECT_NEAR(GradNorm(ps), 1.0f, 1e-5);
  EXPECT_FLOAT_EQ(ClipGradNorm(ps, 20.0f), GradNorm(ps));  // below the limit: unchanged
  Parameter ta("a", {2}, 1, 2), tb("b", {2}, 1, 2);
  ParameterSet target;
  target.Add(ta, "a");
  target.Add(tb, "b");
  a.value.Fill(1.0f);
  PolyakUpdate(target, ps, 0.25f);
  EXPECT_FLOAT_EQ(ta.value.at(0), 0.25f);
  PolyakUpdate(target, ps, 0.25f);
  EXPECT_FLOAT_EQ(ta.value.at(0), 0.4375f);
  ParameterSet wrong;
  wrong.Add(tb, "b");
  ExpectError([&] { PolyakUpdate(wrong, ps, 0.1f); }, "sets have 1 and 2 parameters");
}

TEST(NnCheckpoint, RoundTripAndExactMismatchMessages) {
  Rng rng(9);
  Mlp net({6, {8}, 4, Act::kNone}, rng);
  ParameterSet ps = net.Parameters("pi.");
  Adam opt;
  opt.AddGroup(ps, 1e-3f);
  for (size_t i = 0; i < ps.size(); ++i) ps[i].grad.Fill(0.1f);
  opt.Step();
  const std::string path = TmpPath("nn_ckpt.safetensors");
  SaveCheckpoint(path, ps, &opt, {{"note", "test"}});

  Rng rng2(10);
  Mlp other({6, {8}, 4, Act::kNone}, rng2);
  ParameterSet ps2 = other.Parameters("pi.");
  Adam opt2;
  opt2.AddGroup(ps2, 1e-3f);
  LoadCheckpoint(path, ps2, &opt2);
  for (size_t i = 0; i < ps.size(); ++i) {
    for (int64_t k = 0; k < ps[i].value.size(); ++k)
      ASSERT_EQ(ps[i].value.at(k), ps2[i].value.at(k));
  }
  EXPECT_EQ(opt2.steps(), 1);
  EXPECT_EQ(opt2.moments().m[opt2.slots()[0].offset], opt.moments().m[opt.slots()[0].offset]);
  // PyTorch names and shapes in the file.
  auto file = SafetensorsFile::Open(path);
  EXPECT_EQ(file->Get("pi.0.weight").shape, (std::vector<int64_t>{8, 6}));
  EXPECT_TRUE(file->Has("optim.pi.0.weight.exp_avg_sq"));

  Rng rng3(11);
  Mlp wider({6, {8}, 5, Act::kNone}, rng3);
  ParameterSet ps3 = wider.Parameters("pi.");
  const Tensor before = ps3[0].value;
  ExpectError(
      [&] { LoadParameters(*file, ps3, "", false); },
      "'pi.1.weight' has shape [4,8] (expected [5,8]); 'pi.1.bias' has shape [4] (expected [5])");
  EXPECT_EQ(ps3[0].value.at(0), before.at(0));  // all or nothing
  ParameterSet renamed = net.Parameters("policy.");
  ExpectError([&] { LoadParameters(*file, renamed, "", false); },
              "missing 'policy.0.weight' (expected F32 [8,6])");
  ParameterSet fewer;
  fewer.Add(net.Parameters("pi.")[0], "pi.0.weight");
  ExpectError([&] { LoadParameters(*file, fewer, "pi.", true); }, "unexpected 'pi.0.bias' F32 [8]");
  ExpectError([&] { LoadCheckpoint(path, fewer, nullptr); }, "unexpected 'pi.0.bias'");
  EXPECT_THROW(LoadCheckpoint(TmpPath("missing.safetensors"), ps2, nullptr), iwm::Error);
}

}  // namespace
}  // namespace iwm::nn
