// World model: parameter counts, two-hot, running scale, finite-difference gradient checks
// of the fused blocks.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "agent/running_scale.h"
#include "agent/world_model.h"
#include "core/error.h"
#include "core/rng.h"
#include "nn/conv_winograd.h"
#include "nn/tape.h"
#include "nn/two_hot.h"
#include "small_config.h"

using namespace iwm::agent;
using namespace iwm::nn;  // the conv kernels

TEST(AgentModel, FiveMPresetHasExactParameterCount) {
  AgentConfig c;
  c.ApplyPreset("5M");
  c.action_dim = 6;
  WorldModel wm(c);
  EXPECT_EQ(wm.NumLearnable(), 6061834);
  EXPECT_EQ(wm.feat(), 2048);
  EXPECT_EQ(wm.model().Find("encoder.depth.conv0.weight") >= 0, true);
  EXPECT_EQ(wm.model().params()[wm.model().Find("dynamics.1.ln.bias")].shape[0], 512);
  EXPECT_EQ(wm.model().params()[wm.model().Find("q.3.0.weight")].shape[1], 518);
}

TEST(AgentModel, BlindModelDropsOnlyTheConvStack) {
  AgentConfig c;
  c.use_depth = false;
  WorldModel wm(c);
  EXPECT_EQ(wm.NumLearnable(), 6061834 - 45728);
}

TEST(AgentModel, TwoHotRoundTrip) {
  TwoHotSpec s;
  float p[101];
  for (float x : {-3000.0f, -2.5f, 0.0f, 0.7f, 13.0f, 20000.0f}) {
    TwoHot(s, x, p);
    float sum = 0, ey = 0;
    for (int j = 0; j < 101; ++j) {
      sum += p[j];
      ey += p[j] * s.Bin(j);
    }
    EXPECT_NEAR(sum, 1.0f, 1e-6f);
    EXPECT_NEAR(Symexp(ey), x, std::fabs(x) * 1e-4f + 1e-5f);
  }
  TwoHot(s, 1e9f, p);
  EXPECT_FLOAT_EQ(p[100], 1.0f);
}

TEST(AgentModel, RunningScalePercentilesMatchTorchQuantile) {
  std::vector<float> x(256);
  for (int i = 0; i < 256; ++i) x[i] = float(i);
  RunningScale rs;
  rs.Update(x.data(), 256);
  // P95 - P5 = 242.25 - 12.75 = 229.5; S = 1 + 0.01 (229.5 - 1)
  EXPECT_NEAR(rs.value(), 1.0f + 0.01f * 228.5f, 1e-4f);
}

// Finite differences of a scalar loss sum(w . z) through the encoder's blocks (the conv stack
// and two MlpBlocks) on a tape.
TEST(AgentModel, GradientsMatchFiniteDifferences) {
  const AgentConfig c = GradCheckConfig();
  WorldModel wm(c);
  wm.Init(3);
  iwm::Rng rng(5);
  // Perturb LayerNorm affine parameters so their gradients are tested too.
  for (float& v : wm.model().values()) v += 0.05f * rng.NormalF();
  const int n = 3, S2 = 40 * 40;
  std::vector<float> depth(n * S2), prop(n * 5);
  for (auto& v : depth) v = rng.UniformF() - 0.5f;
  for (auto& v : prop) v = rng.NormalF();
  Mat w(n, 16);
  for (int i = 0; i < w.size(); ++i) w.data()[i] = rng.NormalF();
  iwm::nn::Tape tape;
  auto encode = [&](bool grad) {
    tape.Reset();
    tape.SetGradEnabled(grad);
    iwm::nn::Var d = tape.Input(n, S2), q = tape.Input(n, 5);
    std::copy(depth.begin(), depth.end(), tape.MutableValue(d).data());
    std::copy(prop.begin(), prop.end(), tape.MutableValue(q).data());
    return wm.Encode(d, q);
  };
  auto loss = [&]() {  // the inference path (a grad-disabled tape)
    const iwm::nn::Tensor& z2 = encode(false).value();
    double l = 0;
    for (int i = 0; i < z2.size(); ++i) l += double(z2.data()[i]) * w.data()[i];
    return l;
  };
  // The gradient of sum(w . z) from the encoder's blocks on a tape (seed w at z).
  wm.model().ZeroGrad();
  iwm::nn::Var z = encode(true);
  iwm::nn::Tensor seed(n, 16);
  seed.map() = w;
  tape.Backward(z, seed);
  std::vector<float> g(wm.model().grads().begin(), wm.model().grads().end());
  auto& vals = wm.model().values();
  int checked = 0;
  for (const auto& p : wm.model().params()) {
    if (p.offset >= wm.encoder_size()) break;
    for (size_t k = 0; k < std::min<size_t>(p.size, 4); ++k) {
      const size_t i = p.offset + (k * 7919) % p.size;
      const float old = vals[i];
      const float h = 1e-3f;
      vals[i] = old + h;
      const double lp = loss();
      vals[i] = old - h;
      const double lm = loss();
      vals[i] = old;
      const double fd = (lp - lm) / (2 * h);
      EXPECT_NEAR(g[i], fd, 2e-3 + 2e-2 * std::fabs(fd)) << p.name << "[" << i - p.offset << "]";
      ++checked;
    }
  }
  EXPECT_GT(checked, 30);
}

// The direct NHWC kernels (channels % 16 == 0) against the im2col + GEMM path: forward
// features and every conv parameter gradient, for 16 and 32 channels.
TEST(AgentModel, DirectConvMatchesIm2colGemm) {
  for (int ch : {16, 32}) {
    AgentConfig c;
    c.image_size = 48;
    c.num_channels = ch;
    WorldModel wm(c);
    wm.Init(7);
    ConvStack& conv = wm.depth();
    if (!DirectConvSupported(ch))
      GTEST_SKIP() << "the direct conv kernels need AVX-512; this build uses im2col + GEMM";
    ASSERT_TRUE(conv.direct());
    iwm::Rng rng(9);
    const int n = 11, S2 = 48 * 48;
    std::vector<float> x(n * S2);
    for (auto& v : x) v = rng.UniformF() - 0.5f;
    Mat dy(n, conv.out_dim());
    for (int i = 0; i < dy.size(); ++i) dy.data()[i] = rng.NormalF();
    auto run = [&](bool direct, Mat* out, std::vector<float>* grad) {
      conv.set_direct(direct);
      conv.set_winograd(false);  // the Winograd layer is compared on its own below
      ConvCache cache;
      wm.model().ZeroGrad();
      out->resize(n, conv.out_dim());
      conv.Forward(x.data(), n, out->data(), &cache);
      conv.Backward(cache, dy);
      grad->assign(wm.model().grads().begin(), wm.model().grads().begin() + wm.encoder_size());
    };
    Mat o1, o2;
    std::vector<float> g1, g2;
    run(true, &o1, &g1);
    run(false, &o2, &g2);
    EXPECT_LE((o1 - o2).cwiseAbs().maxCoeff(), 1e-6f * std::max(1.0f, o2.cwiseAbs().maxCoeff()));
    for (const auto& p : wm.model().params()) {
      if (p.name.rfind("encoder.depth.", 0) != 0) continue;
      float gmax = 0, diff = 0;
      for (size_t i = p.offset; i < p.offset + p.size; ++i) {
        gmax = std::max(gmax, std::fabs(g2[i]));
        diff = std::max(diff, std::fabs(g1[i] - g2[i]));
      }
      EXPECT_LE(diff, 1e-5f * gmax) << p.name << " channels " << ch;
    }
  }
}

// The Winograd forward of the k5 s2 layer against the direct kernel on random inputs and
// weights: sizes where the 3x3 output tiles cover the output exactly (45 -> 21) and where the
// last tiles stick out (25 -> 11, 30 -> 13), for 16, 32 and 64 channels; ReLU on and off;
// the weight gradient accumulated over two images; the input gradient.
TEST(AgentModel, WinogradConvMatchesDirect) {
  for (int co : {16, 32, 64})
    for (int hi : {45, 25, 30}) {
      ConvGeom g;
      g.k = 5;
      g.s = 2;
      g.ci = co;
      g.co = co;
      g.hi = hi;
      g.ho = (hi - 5) / 2 + 1;
      if (!WinogradSupported(g)) GTEST_SKIP() << "the Winograd conv needs AVX-512";
      iwm::Rng rng(uint64_t(31 * co + hi));
      std::vector<float> in(size_t(hi) * hi * g.ci), w(size_t(co) * g.ci * 25), bias(co);
      for (auto& v : in) v = rng.UniformF();  // post-ReLU activations are >= 0
      for (auto& v : w) v = 0.1f * (rng.UniformF() - 0.5f);
      for (auto& v : bias) v = 0.1f * (rng.UniformF() - 0.5f);
      // Direct kernel layout [ky][kx][ci][co].
      std::vector<float> wt(w.size());
      for (int o = 0; o < co; ++o)
        for (int c = 0; c < g.ci; ++c)
          for (int k = 0; k < 25; ++k)
            wt[(size_t(k) * g.ci + c) * co + o] = w[(size_t(o) * g.ci + c) * 25 + k];
      std::vector<float> u(WinogradWeightSize(g)), scratch(WinogradScratchSize(g));
      WinogradTransformWeights(g, w.data(), u.data());
      for (bool relu : {false, true}) {
        std::vector<float> o1(size_t(g.ho) * g.ho * co, -7.0f), o2(o1.size(), -9.0f);
        DirectConvForward(g, in.data(), wt.data(), bias.data(), relu, o1.data());
        WinogradForward(g, in.data(), u.data(), bias.data(), relu, scratch.data(), o2.data());
        float omax = 0, diff = 0;
        for (size_t i = 0; i < o1.size(); ++i) {
          omax = std::max(omax, std::fabs(o1[i]));
          diff = std::max(diff, std::fabs(o1[i] - o2[i]));
        }
        EXPECT_GT(omax, 0.1f);
        EXPECT_LE(diff, 1e-5f * omax) << "co " << co << " hi " << hi << " relu " << relu;
      }
      // Weight gradient accumulated over two images (dout of either sign).
      std::vector<float> in2(in.size()), dout(size_t(2) * g.ho * g.ho * co);
      for (auto& v : in2) v = rng.UniformF();
      for (auto& v : dout) v = rng.UniformF() - 0.5f;
      std::vector<float> dw1(w.size(), 0.0f), dw2(w.size(), 0.0f), mw(WinogradGradAccSize(g), 0.0f);
      const size_t osz = size_t(g.ho) * g.ho * co;
      for (int i = 0; i < 2; ++i) {
        const float* x = i == 0 ? in.data() : in2.data();
        DirectConvWeightGrad(g, x, dout.data() + i * osz, dw1.data());
        WinogradWeightGradAccumulate(g, x, dout.data() + i * osz, scratch.data(), mw.data());
      }
      WinogradWeightGradFinish(g, mw.data(), dw2.data());
      float gmax = 0, gdiff = 0;
      for (size_t i = 0; i < dw1.size(); ++i) {
        gmax = std::max(gmax, std::fabs(dw1[i]));
        gdiff = std::max(gdiff, std::fabs(dw1[i] - dw2[i]));
      }
      EXPECT_GT(gmax, 0.1f);
      EXPECT_LE(gdiff, 1e-5f * gmax) << "weight gradient, co " << co << " hi " << hi;
      // Input gradient (the direct kernel wants [co][ky][kx][ci]).
      std::vector<float> wp(w.size()), ub(WinogradBackwardWeightSize(g));
      std::vector<float> bscratch(WinogradBackwardScratchSize(g));
      for (int o = 0; o < co; ++o)
        for (int c = 0; c < g.ci; ++c)
          for (int k = 0; k < 25; ++k)
            wp[(size_t(o) * 25 + k) * g.ci + c] = w[(size_t(o) * g.ci + c) * 25 + k];
      WinogradTransformBackwardWeights(g, w.data(), ub.data());
      std::vector<float> din1(in.size(), -3.0f), din2(in.size(), -5.0f);
      DirectConvBackwardData(g, dout.data(), wp.data(), din1.data());
      WinogradBackwardData(g, dout.data(), ub.data(), bscratch.data(), din2.data());
      float dmax = 0, ddiff = 0;
      for (size_t i = 0; i < din1.size(); ++i) {
        dmax = std::max(dmax, std::fabs(din1[i]));
        ddiff = std::max(ddiff, std::fabs(din1[i] - din2[i]));
      }
      EXPECT_GT(dmax, 0.01f);
      EXPECT_LE(ddiff, 1e-5f * dmax) << "input gradient, co " << co << " hi " << hi;
    }
}

// agent.model:rollout's loop (WorldModel::RollOut): each step is the reward head and the
// dynamics on [z, a], and a rollout continues as two shorter ones.
TEST(AgentModel, RollOutComposesDynamicsAndReward) {
  AgentConfig c;
  c.ApplyPreset("1M");
  c.use_depth = false;
  c.prop_dim = 5;
  c.action_dim = 2;
  c.mlp_dim = 32;
  c.latent_dim = 16;
  c.enc_dim = 32;
  WorldModel wm(c);
  wm.Init(4);
  iwm::Rng rng(9);
  Mat z(3, 16), a0(3, 2), a1(3, 2);
  for (int i = 0; i < z.size(); ++i) z.data()[i] = rng.UniformF();
  for (int i = 0; i < a0.size(); ++i) a0.data()[i] = 2 * rng.UniformF() - 1;
  for (int i = 0; i < a1.size(); ++i) a1.data()[i] = 2 * rng.UniformF() - 1;
  const WorldModel::Rollout two = wm.RollOut(z, {a0, a1});
  ASSERT_EQ(two.latents.size(), 3u);
  ASSERT_EQ(two.rewards.size(), 2u);
  MlpBlockCache dc, rc;
  WorldModel::Concat(z, a0, &dc.Input(3, 18));
  rc.Input(3, 18) = dc.Input(3, 18);
  const Mat z1 = wm.dynamics().Forward(dc);
  std::vector<float> r0(3);
  DecodeRows(wm.two_hot(), wm.reward().Forward(rc).data(), 3, r0.data());
  EXPECT_EQ(two.latents[1], z1);
  EXPECT_EQ(two.rewards[0], r0);
  const WorldModel::Rollout rest = wm.RollOut(two.latents[1], {a1});
  EXPECT_EQ(rest.latents[1], two.latents[2]);
  EXPECT_EQ(rest.rewards[0], two.rewards[1]);
  EXPECT_THROW(wm.RollOut(z, {Mat(2, 2)}), iwm::Error);
}
