// nn.conv2d (a one-layer ConvStack on ConvLayer) against a naive reference loop in double: forward, input,
// weight and bias gradients, for shapes that take the direct kernels (16 channels), Winograd
// (k5 s2), a one-channel first layer (direct forward and weight gradient, im2col input
// gradient), and im2col + GEMM (odd channel counts, non-square images); with and without
// (zero) bias and fused ReLU.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/rng.h"
#include "nn/conv_layer.h"
#include "nn/conv_winograd.h"
#include "nn/nn.h"

namespace iwm::nn {
namespace {

struct Case {
  int c, o, h, w, k, s;
  bool bias, relu;
  ConvLayer::Path fwd, dgrad;  // expected with the direct kernels compiled in
};

struct Ref {
  std::vector<double> y, dx, dw, db;
};

// y = conv(x, w) + b (ReLU'd), then the gradients of sum(seed * y), all in CHW order.
Ref Reference(const Case& cs, int batch, const Tensor& x, const Tensor& w, const Tensor& b,
              const Tensor& seed) {
  const int oh = (cs.h - cs.k) / cs.s + 1, ow = (cs.w - cs.k) / cs.s + 1;
  Ref r;
  r.y.assign(size_t(batch) * cs.o * oh * ow, 0.0);
  r.dx.assign(size_t(x.size()), 0.0);
  r.dw.assign(size_t(w.size()), 0.0);
  r.db.assign(size_t(cs.o), 0.0);
  auto xi = [&](int n, int c, int y, int xx) {
    return (int64_t(n) * cs.c + c) * cs.h * cs.w + int64_t(y) * cs.w + xx;
  };
  auto wi = [&](int o, int c, int ky, int kx) {
    return ((int64_t(o) * cs.c + c) * cs.k + ky) * cs.k + kx;
  };
  for (int n = 0; n < batch; ++n)
    for (int o = 0; o < cs.o; ++o)
      for (int oy = 0; oy < oh; ++oy)
        for (int ox = 0; ox < ow; ++ox) {
          double acc = cs.bias ? b.at(o) : 0.0;
          for (int c = 0; c < cs.c; ++c)
            for (int ky = 0; ky < cs.k; ++ky)
              for (int kx = 0; kx < cs.k; ++kx)
                acc +=
                    double(w.at(wi(o, c, ky, kx))) * x.at(xi(n, c, oy * cs.s + ky, ox * cs.s + kx));
          const int64_t yi = ((int64_t(n) * cs.o + o) * oh + oy) * ow + ox;
          if (cs.relu) acc = std::max(acc, 0.0);
          r.y[yi] = acc;
          const double d = cs.relu && acc <= 0.0 ? 0.0 : seed.at(yi);
          r.db[o] += d;
          for (int c = 0; c < cs.c; ++c)
            for (int ky = 0; ky < cs.k; ++ky)
              for (int kx = 0; kx < cs.k; ++kx) {
                const int64_t i = xi(n, c, oy * cs.s + ky, ox * cs.s + kx);
                r.dx[i] += d * w.at(wi(o, c, ky, kx));
                r.dw[wi(o, c, ky, kx)] += d * x.at(i);
              }
        }
  return r;
}

void ExpectClose(const std::vector<double>& ref, const Tensor& got, const std::string& what) {
  ASSERT_EQ(int64_t(ref.size()), got.size()) << what;
  double scale = 0, err = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    scale = std::max(scale, std::abs(ref[i]));
    err = std::max(err, std::abs(ref[i] - got.at(int64_t(i))));
  }
  EXPECT_GT(scale, 0.0) << what;
  EXPECT_LE(err, 2e-5 * scale) << what;
}

TEST(NnConv, OpMatchesNaiveLoopOnEveryKernelPath) {
  using P = ConvLayer::Path;
  const Case cases[] = {
      {16, 16, 40, 40, 3, 1, true, false, P::kDirect, P::kDirect},  // several chunks
      {16, 16, 23, 23, 3, 2, false, true, P::kDirect, P::kDirect},
      {16, 32, 15, 15, 5, 2, true, true, P::kWinograd, P::kWinograd},
      {1, 16, 20, 20, 7, 2, true, true, P::kDirect, P::kGemm},
      {3, 5, 10, 9, 3, 2, true, true, P::kGemm, P::kGemm},
      {16, 16, 12, 11, 3, 1, false, false, P::kGemm, P::kGemm},  // not square
  };
  for (const Case& cs : cases) {
    const std::string name = std::to_string(cs.c) + "->" + std::to_string(cs.o) + " " +
                             std::to_string(cs.h) + "x" + std::to_string(cs.w) + " k" +
                             std::to_string(cs.k) + " s" + std::to_string(cs.s);
    const ConvLayer layer(cs.c, cs.h, cs.w, cs.o, cs.k, cs.s);
    if (DirectConvSupported(16)) {
      const bool wino = cs.fwd == P::kWinograd;
      if (!wino || WinogradSupported(ConvGeom{cs.k, cs.s, cs.c, cs.h, layer.oh(), cs.o})) {
        EXPECT_EQ(layer.forward_path(), cs.fwd) << name;
        EXPECT_EQ(layer.input_grad_path(), cs.dgrad) << name;
      }
    } else {
      EXPECT_EQ(layer.forward_path(), P::kGemm) << name;
    }
    Rng rng(uint64_t(cs.c * 131 + cs.h));
    const int batch = 3;
    Tensor x = Tensor::Image(batch, cs.c, cs.h, cs.w);
    for (int64_t i = 0; i < x.size(); ++i) x.at(i) = rng.NormalF();
    Rng init(1);
    Conv2d conv(cs.c, cs.o, cs.k, cs.s, init, cs.relu ? Act::kRelu : Act::kNone);
    Parameter &w = conv.weight(), &b = conv.bias();
    for (int64_t i = 0; i < w.value.size(); ++i) w.value.at(i) = 0.2f * rng.NormalF();
    for (int64_t i = 0; i < b.value.size(); ++i) b.value.at(i) = 0.2f * rng.NormalF();
    if (!cs.bias) b.value.SetZero();  // the reference then has none
    Tape t;
    Var xv = t.Input(x, true);
    Var y = conv.Forward(xv);
    Tensor seed(y.rows(), y.cols());
    for (int64_t i = 0; i < seed.size(); ++i) seed.at(i) = rng.NormalF();
    t.Backward(y, seed);
    const Ref ref = Reference(cs, batch, x, w.value, b.value, seed);
    ExpectClose(ref.y, y.value(), name + " forward");
    ExpectClose(ref.dx, t.Grad(xv), name + " input gradient");
    ExpectClose(ref.dw, w.grad, name + " weight gradient");
    ExpectClose(ref.db, b.grad, name + " bias gradient");  // the layer always has one
  }
}

// One Conv2d layer on two image sizes in one recording: each node keeps its input size, so the
// first node's backward, run after the second's forward, works on its own geometry again; the
// weight and bias gradients are the sums of the two taken apart.
TEST(NnConv, OneLayerServesTwoImageSizesOnOneTape) {
  Rng init(3), rng(4);
  Conv2d conv(16, 16, 5, 2, init, Act::kRelu);
  Tensor a = Tensor::Image(3, 16, 25, 25), b = Tensor::Image(2, 16, 13, 13);
  for (Tensor* x : {&a, &b})
    for (int64_t i = 0; i < x->size(); ++i) x->at(i) = rng.NormalF();
  auto grads = [&](bool use_a, bool use_b) {
    conv.weight().grad.SetZero();
    conv.bias().grad.SetZero();
    Tape t;
    Var loss;
    if (use_a) loss = Sum(Square(conv.Forward(t.Input(a))));
    if (use_b) {
      Var lb = Sum(Square(conv.Forward(t.Input(b))));
      loss = use_a ? Add(loss, lb) : lb;
    }
    t.Backward(loss);
    std::vector<float> g = conv.weight().grad.ToVector(), gb = conv.bias().grad.ToVector();
    g.insert(g.end(), gb.begin(), gb.end());
    return g;
  };
  const std::vector<float> ga = grads(true, false), gb = grads(false, true),
                           both = grads(true, true);
  float scale = 0.0f;
  for (float v : both) scale = std::max(scale, std::fabs(v));
  ASSERT_GT(scale, 0.0f);
  for (size_t i = 0; i < both.size(); ++i)
    ASSERT_NEAR(both[i], ga[i] + gb[i], 1e-5f * scale) << "gradient element " << i;
}

}  // namespace
}  // namespace iwm::nn
