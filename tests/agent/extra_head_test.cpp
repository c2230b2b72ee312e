// The worked example of docs/agent.md "Adding a head": an extra head on the world model's
// latent z, declared as an nn::MlpBlock, its loss recorded on a tape (no backward pass of its
// own), and two checks: central finite differences of every parameter it touches, and the
// blocks' own backward calls chained by hand (which must give the same gradients).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "agent/world_model.h"
#include "core/rng.h"
#include "nn/nn.h"
#include "nn/ops.h"
#include "small_config.h"

namespace {
using namespace iwm::agent;

TEST(AgentExtraHead, TapeGradientsMatchFiniteDifferencesAndTheBlocks) {
  const AgentConfig c = GradCheckConfig();
  WorldModel wm(c);
  wm.Init(3);
  const int n = 3, L = c.latent_dim, M = c.mlp_dim, S2 = 40 * 40;

  // 1. Declare the head: z -> NormedLinear(M, Mish) -> Linear(1), its parameters in a store of
  //    its own (in the model: the model's store, so Adam, clipping and checkpoints cover it).
  ParamStore store;
  MlpBlock head;
  head.Create(&store, "contact.", {{L, M, true, Act::kMish}, {M, 1, false, Act::kNone}},
              c.simnorm_dim);
  store.Allocate();
  iwm::Rng rng(11);
  head.Init(rng, false);
  for (float& v : store.values()) v += 0.05f * rng.NormalF();  // LN affine away from 1 / 0

  std::vector<float> depth(n * S2), prop(n * 5), target(n);
  for (auto& v : depth) v = rng.UniformF() - 0.5f;
  for (auto& v : prop) v = rng.NormalF();
  for (auto& v : target) v = rng.NormalF();

  // 2. Its loss on a tape, as the model step (agent/update.cpp) records its losses: the
  //    encoder (WorldModel::Encode), the head (nn::MlpBlockOp), mean (head(z) - target)^2.
  //    3. No backward of its own: Tape::Backward forms the head's gradients and sends dz on
  //    through the encoder.
  iwm::nn::Tape tape;
  auto input = [&](const std::vector<float>& v, int cols) {
    iwm::nn::Var x = tape.Input(n, cols);
    std::memcpy(tape.MutableValue(x).data(), v.data(), sizeof(float) * n * cols);
    return x;
  };
  auto loss_of = [&](bool backward) {
    tape.Reset();
    iwm::nn::Var z = wm.Encode(input(depth, S2), input(prop, 5));
    iwm::nn::Var l = iwm::nn::Mse(iwm::nn::MlpBlockOp(head, z, true), input(target, 1));
    if (backward) tape.Backward(l);
    return double(l.value()(0, 0));
  };
  wm.model().ZeroGrad();
  store.ZeroGrad();
  const double loss = loss_of(true);

  // 4. Finite differences: the head's parameters and the encoder's.
  int checked = 0;
  auto check = [&](ParamStore& s, size_t end) {
    std::vector<float> g(s.grads().begin(), s.grads().end());
    for (const auto& p : s.params()) {
      if (p.offset >= end) break;
      for (size_t k = 0; k < std::min<size_t>(p.size, 4); ++k) {
        const size_t i = p.offset + (k * 7919) % p.size;
        float& v = s.values()[i];
        const float old = v, h = 1e-3f;
        v = old + h;
        const double lp = loss_of(false);
        v = old - h;
        const double lm = loss_of(false);
        v = old;
        const double fd = (lp - lm) / (2 * h);
        EXPECT_NEAR(g[i], fd, 2e-3 + 2e-2 * std::fabs(fd)) << p.name << "[" << i - p.offset << "]";
        ++checked;
      }
    }
  };
  check(store, store.size());
  check(wm.model(), wm.encoder_size());
  EXPECT_GT(checked, 40);

  // 5. The tape adds nothing to the numbers: the blocks' own backward calls, chained by
  //    hand, give the same gradients to the bit.
  const std::vector<float> g_head(store.grads().begin(), store.grads().end());
  const std::vector<float> g_model(wm.model().grads().begin(), wm.model().grads().end());
  wm.model().ZeroGrad();
  store.ZeroGrad();
  // The encoder z = fuse(depth(x) + prop(q)), its activations kept for the backward.
  iwm::nn::ConvCache conv;
  MlpBlockCache pc, fc, hc;
  Mat feat(n, wm.feat()), dz(n, L), ds(n, wm.feat());
  wm.depth().Forward(depth.data(), n, feat.data(), &conv);
  pc.Input(n, 5) = Eigen::Map<const Mat>(prop.data(), n, 5);
  fc.Input(n, wm.feat()) = feat + wm.prop().Forward(pc);
  hc.Input(n, L) = wm.fuse().Forward(fc);
  const Mat& y = head.Forward(hc);
  Mat dy(n, 1);
  double hand_loss = 0;
  for (int r = 0; r < n; ++r) {
    hand_loss += double(y(r, 0) - target[r]) * (y(r, 0) - target[r]) / n;
    dy(r, 0) = 2.0f / float(n) * (y(r, 0) - target[r]);
  }
  EXPECT_NEAR(hand_loss, loss, 1e-6 * loss);
  head.Backward(hc, dy, true, dz.data(), L);
  wm.fuse().Backward(fc, dz, true, ds.data(), wm.feat());
  wm.prop().Backward(pc, ds, true);
  wm.depth().Backward(conv, ds);
  for (size_t i = 0; i < g_head.size(); ++i) ASSERT_EQ(store.grads()[i], g_head[i]) << i;
  for (size_t i = 0; i < g_model.size(); ++i) ASSERT_EQ(wm.model().grads()[i], g_model[i]) << i;
}

}  // namespace
