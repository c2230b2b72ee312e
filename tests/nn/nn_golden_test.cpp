// Golden test against PyTorch (tests/golden/make_nn_golden.py, float32 on the CPU): the same
// small TD-MPC2-shaped graph built from our layers must reproduce PyTorch's outputs and the
// gradients of every parameter and of the action input to 1e-5 relative (max abs error
// over the tensor divided by the tensor's max abs value).
#include <gtest/gtest.h>

#include <cmath>

#include "core/rng.h"
#include "core/safetensors.h"
#include "nn/nn.h"

namespace iwm::nn {
namespace {

constexpr double kTol = 1e-5;

Tensor FromView(const TensorView& v) {
  const int64_t rows = v.shape.empty() ? 1 : v.shape[0];
  const int64_t n = NumElements(v.shape);
  Tensor t(rows, rows ? n / rows : 0);
  std::memcpy(t.data(), v.data, n * sizeof(float));
  return t;
}

double RelErr(const float* a, const float* b, int64_t n) {
  double err = 0, scale = 0;
  for (int64_t i = 0; i < n; ++i) {
    err = std::max(err, std::abs(double(a[i]) - b[i]));
    scale = std::max(scale, std::abs(double(b[i])));
  }
  return scale > 0 ? err / scale : err;
}

void Expect(const std::string& what, const Tensor& ours, const TensorView& ref) {
  ASSERT_EQ(ours.size(), NumElements(ref.shape)) << what;
  const double e = RelErr(ours.data(), static_cast<const float*>(ref.data), ours.size());
  EXPECT_LE(e, kTol) << what << " relative error " << e;
}

TEST(NnGolden, MatchesPyTorchOutputsAndGradients) {
  auto file = SafetensorsFile::Open(IWM_SOURCE_DIR "/tests/golden/nn_golden.safetensors");
  Rng rng(3);
  const int64_t A = 4, K = 3, BINS = 11, LAT = 32;
  Conv2d c0(1, 8, 7, 2, rng), c2(8, 8, 5, 2, rng), c4(8, 8, 3, 2, rng), c6(8, 4, 3, 1, rng);
  Mlp proj({256, {}, LAT, Act::kSimNorm}, rng);
  Mlp dyn({LAT + A, {32}, LAT, Act::kSimNorm}, rng);
  Mlp pi({LAT, {32}, 2 * A, Act::kNone}, rng);
  Ensemble q(K, {LAT + A, {32, 32}, BINS, Act::kNone}, rng);
  ParameterSet all;
  all.Add(c0, "conv.0.");
  all.Add(c2, "conv.2.");
  all.Add(c4, "conv.4.");
  all.Add(c6, "conv.6.");
  all.Add(proj, "proj.");
  all.Add(dyn, "dyn.");
  all.Add(pi, "pi.");
  all.Add(q, "q.");
  LoadParameters(*file, all, "param.", /*strict=*/true);

  Tape t;
  Tensor img = FromView(file->Get("in.img"));
  img.SetImageShape(1, 96, 96);
  Var x = t.Input(img);
  Var action = t.Input(FromView(file->Get("in.action")), /*requires_grad=*/true);
  Var eps = t.Input(FromView(file->Get("in.eps")));
  Var z_target = t.Input(FromView(file->Get("in.z_target")));
  Var twohot = t.Input(FromView(file->Get("in.twohot")));

  Var h = Relu(c0.Forward(x));
  h = Relu(c2.Forward(h));
  h = Relu(c4.Forward(h));
  Var feat = c6.Forward(h);
  Var z = proj.Forward(feat);
  Var za = Concat({z, action});
  Var z1 = dyn.Forward(za);
  Var qv = q.Forward(za);
  Var ce_parts[3];
  for (int k = 0; k < K; ++k) ce_parts[k] = SoftCrossEntropy(q.Member(qv, k), twohot);
  Var ce = Concat(ce_parts, 3);
  Var loss_q = Mean(ce);
  Var loss_cons = Mse(z1, z_target);
  Var po = pi.Forward(z);
  Var mu = SliceCols(po, 0, A), raw = SliceCols(po, A, A);
  Var log_std = AddScalar(Scale(AddScalar(Tanh(raw), 1.0f), 6.0f), -10.0f);
  Var u = mu + Exp(log_std) * eps;
  Var a_pi = Tanh(u);
  Var loss_pi = Mean(Log(AddScalar(Scale(Square(a_pi), -1.0f), 1.0f + 1e-6f))) + Mean(Softplus(u)) +
                Mean(Sigmoid(mu));
  Var loss = Scale(loss_cons, 20.0f) + Scale(loss_q, 0.1f) + loss_pi;
  all.ZeroGrad();
  t.Backward(loss);

  Expect("feat", feat.value(), file->Get("out.feat"));
  Expect("z", z.value(), file->Get("out.z"));
  Expect("z1", z1.value(), file->Get("out.z1"));
  Expect("q", qv.value(), file->Get("out.q"));
  Expect("ce", ce.value(), file->Get("out.ce"));
  Expect("a_pi", a_pi.value(), file->Get("out.a_pi"));
  Tensor losses(1, 4);
  losses.at(0) = loss_cons.value().at(0);
  losses.at(1) = loss_q.value().at(0);
  losses.at(2) = loss_pi.value().at(0);
  losses.at(3) = loss.value().at(0);
  Expect("losses", losses, file->Get("out.losses"));
  for (size_t i = 0; i < all.size(); ++i) {
    Expect("grad of " + all.name(i), all[i].grad, file->Get("grad." + all.name(i)));
  }
  Expect("grad of the action", t.Grad(action), file->Get("grad.in.action"));
}

}  // namespace
}  // namespace iwm::nn
