// The worked example of docs/agent.md "Adding a head": an extra head on the world model's
// latent z, declared as an nn::MlpBlock, with its loss, its backward pass into the encoder,
// and its two checks: central finite differences of every parameter it touches, and the same
// head built from iwm::nn layers on the tape (which must give the same loss and gradients).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "agent/world_model.h"
#include "core/rng.h"
#include "nn/nn.h"
#include "small_config.h"

namespace {
using namespace iwm::agent;

TEST(AgentExtraHead, GradientsMatchFiniteDifferencesAndTheTape) {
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

  // 2. Its loss, mean (head(enc(o)) - target)^2, and 3. its backward: the head's own
  //    parameter gradients, then dz through the encoder.
  auto loss_of = [&](bool backward) {
    EncCache enc;
    Mat z;
    wm.Encode(depth.data(), prop.data(), n, &z, &enc, backward);
    MlpBlockCache hc;
    hc.Input(n, L) = z;
    const Mat& y = head.Forward(hc);
    double loss = 0;
    Mat dy(n, 1);
    const float s = 2.0f / float(n);
    for (int r = 0; r < n; ++r) {
      loss += double(y(r, 0) - target[r]) * (y(r, 0) - target[r]) / n;
      dy(r, 0) = s * (y(r, 0) - target[r]);
    }
    if (backward) {
      Mat dz;
      head.Backward(hc, dy, true, &dz);
      wm.EncodeBackward(enc, dz);
    }
    return loss;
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

  // 5. The same head from iwm::nn layers on the tape, given the block's weights (the names
  //    match: "contact." + the nn::Mlp's own names). Both run the same kernels in the same
  //    order, so the loss and the head's gradients agree to the bit.
  iwm::Rng unused(1);
  iwm::nn::Mlp ref({L, {M}, 1, iwm::nn::Act::kNone}, unused);
  iwm::nn::ParameterSet ps = ref.Parameters("contact.");
  for (const auto& p : store.params()) {
    iwm::nn::Parameter* q = ps.Find(p.name);
    ASSERT_NE(q, nullptr) << p.name;
    ASSERT_EQ(size_t(q->value.size()), p.size) << p.name;
    std::memcpy(q->value.data(), store.values().data() + p.offset, p.size * sizeof(float));
  }
  EncCache enc;
  Mat z;
  wm.Encode(depth.data(), prop.data(), n, &z, &enc, false);
  iwm::nn::Tensor zt(n, L), tt(n, 1);
  std::memcpy(zt.data(), z.data(), sizeof(float) * n * L);
  std::memcpy(tt.data(), target.data(), sizeof(float) * n);
  iwm::nn::Tape tape;
  iwm::nn::Var zv = tape.Input(zt, true);
  iwm::nn::Var l = iwm::nn::Mse(ref.Forward(zv), tape.Input(tt));
  tape.Backward(l);
  EXPECT_NEAR(l.value()(0, 0), loss, 1e-6 * std::fabs(loss));
  for (const auto& p : store.params()) {
    const iwm::nn::Parameter* q = ps.Find(p.name);
    for (size_t i = 0; i < p.size; ++i)
      ASSERT_EQ(q->grad.data()[i], store.grads()[p.offset + i]) << p.name << "[" << i << "]";
  }
}

}  // namespace
