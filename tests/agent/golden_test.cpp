// Golden tests against the independent PyTorch implementation of
// tests/golden/make_tdmpc2_golden.py: one full update (losses, every parameter gradient,
// every parameter after the model step, the policy step and the Polyak update) and one
// planner value estimate for fixed candidate sequences. Matched to 1e-4 relative.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "agent/plan_rollout.h"
#include "agent/update.h"
#include "core/json.h"
#include "core/safetensors.h"

using namespace iwm;
using namespace iwm::agent;

namespace {

const char* kFixture = IWM_SOURCE_DIR "/tests/golden/tdmpc2_golden.safetensors";

std::vector<float> F32(const SafetensorsFile& f, const std::string& n) {
  const TensorView& v = f.Get(n);
  EXPECT_EQ(v.dtype, DType::kF32) << n;
  const float* p = static_cast<const float*>(v.data);
  return std::vector<float>(p, p + NumElements(v.shape));
}

std::vector<int32_t> I32(const SafetensorsFile& f, const std::string& n) {
  const TensorView& v = f.Get(n);
  const int32_t* p = static_cast<const int32_t*>(v.data);
  return std::vector<int32_t>(p, p + NumElements(v.shape));
}

// Relative error of a tensor: max_i |a_i - b_i| / max_i |b_i| (1e-4 required). Elementwise
// relative error is meaningless for entries that are float32 cancellation noise (a gradient
// entry 1e-4 of the tensor's scale carries float32 rounding of the large terms it sums).
double Compare(const std::string& name, const float* a, const std::vector<float>& b) {
  double bmax = 0.0, diff = 0.0;
  for (size_t i = 0; i < b.size(); ++i) {
    bmax = std::max(bmax, double(std::fabs(b[i])));
    diff = std::max(diff, std::fabs(double(a[i]) - b[i]));
  }
  const double rel = diff / std::max(bmax, 1e-30);
  EXPECT_LE(rel, 1e-4) << name << " (max |diff| " << diff << ", max |expected| " << bmax << ")";
  return rel;
}

AgentConfig FixtureConfig(const SafetensorsFile& f, const std::string& pre) {
  Json j = Json::parse(f.metadata().at(pre + "config"));
  return AgentConfig::FromJson(j);
}

void LoadParams(const SafetensorsFile& f, ParamStore& st, const std::string& pre) {
  for (const auto& p : st.params()) {
    const std::vector<float> v = F32(f, pre + "init." + p.name);
    ASSERT_EQ(v.size(), p.size) << p.name;
    std::memcpy(st.values().data() + p.offset, v.data(), v.size() * 4);
  }
}

}  // namespace

// pre: "" for the default model, "ep." for the episodic one (termination head).
void CheckOneUpdate(const std::string& pre) {
  auto f = SafetensorsFile::Open(kFixture);
  const AgentConfig cfg = FixtureConfig(*f, pre);
  WorldModel wm(cfg);
  ASSERT_EQ(wm.has_termination(), pre == "ep.");
  LoadParams(*f, wm.model(), pre);
  LoadParams(*f, wm.policy(), pre);
  LoadParams(*f, wm.target(), pre);
  Updater up(wm);
  up.set_keep_grads(true);
  const int H = cfg.horizon, B = cfg.batch_size, K = cfg.num_q, M = cfg.mlp_dim;
  UpdateBatch b;
  b.depth = F32(*f, pre + "batch.depth");
  b.prop = F32(*f, pre + "batch.prop");
  b.action = F32(*f, pre + "batch.action");
  b.reward = F32(*f, pre + "batch.reward");
  b.term = F32(*f, pre + "batch.term");
  UpdateNoise nz;
  nz.shift = I32(*f, pre + "noise.shift");
  nz.eps_td = F32(*f, pre + "noise.eps_td");
  auto tp = I32(*f, pre + "noise.td_pair");
  nz.td_pair = {tp[0], tp[1]};
  auto mv = F32(*f, pre + "noise.mask_val");
  nz.mask_val.resize(K);
  for (int k = 0; k < K; ++k) {
    nz.mask_val[k].resize(H * B, M);
    std::memcpy(nz.mask_val[k].data(), mv.data() + size_t(k) * H * B * M, 4 * H * B * M);
  }
  nz.eps_pi = F32(*f, pre + "noise.eps_pi");
  auto pp = I32(*f, pre + "noise.pi_pair");
  nz.pi_pair = {pp[0], pp[1]};
  auto mp = F32(*f, pre + "noise.mask_pi");
  for (int h = 0; h < 2; ++h) {
    nz.mask_pi[h].resize((H + 1) * B, M);
    std::memcpy(nz.mask_pi[h].data(), mp.data() + size_t(h) * (H + 1) * B * M, 4 * (H + 1) * B * M);
  }
  const UpdateStats s = up.Step(b, nz);
  const Json st = Json::parse(f->metadata().at(pre + "stats"));
  auto rel = [](double a, double e) { return std::fabs(a - e) / std::max(std::fabs(e), 1e-6); };
  EXPECT_LE(rel(s.consistency_loss, st["consistency_loss"]), 1e-4);
  EXPECT_LE(rel(s.reward_loss, st["reward_loss"]), 1e-4);
  EXPECT_LE(rel(s.value_loss, st["value_loss"]), 1e-4);
  EXPECT_LE(rel(s.total_loss, st["total_loss"]), 1e-4);
  EXPECT_LE(rel(s.termination_loss, st["termination_loss"]), 1e-4);
  EXPECT_LE(rel(s.grad_norm, st["grad_norm"]), 1e-4);
  EXPECT_LE(rel(s.pi_loss, st["pi_loss"]), 1e-4);
  EXPECT_LE(rel(s.pi_grad_norm, st["pi_grad_norm"]), 1e-4);
  EXPECT_LE(rel(s.pi_scale, st["pi_scale"]), 1e-4);
  double worst_grad = 0, worst_after = 0;
  int tensors = 0;
  for (const auto& p : wm.model().params()) {
    worst_grad =
        std::max(worst_grad, Compare("grad." + p.name, up.last_model_grad().data() + p.offset,
                                     F32(*f, pre + "grad." + p.name)));
    ++tensors;
  }
  for (const auto& p : wm.policy().params()) {
    worst_grad = std::max(worst_grad, Compare("grad." + p.name, up.last_pi_grad().data() + p.offset,
                                              F32(*f, pre + "grad." + p.name)));
    ++tensors;
  }
  for (ParamStore* store : {&wm.model(), &wm.policy(), &wm.target()})
    for (const auto& p : store->params()) {
      worst_after =
          std::max(worst_after, Compare("after." + p.name, store->values().data() + p.offset,
                                        F32(*f, pre + "after." + p.name)));
    }
  std::printf(
      "golden update%s: %d gradient tensors, worst relative error %.2e (grads), %.2e (params)\n",
      pre.empty() ? "" : " (episodic)", tensors, worst_grad, worst_after);
}

TEST(AgentGolden, OneUpdateMatchesPyTorch) { CheckOneUpdate(""); }

// Episodic: termination head, BCE loss, gamma (1 - term) TD targets.
TEST(AgentGolden, EpisodicUpdateMatchesPyTorch) { CheckOneUpdate("ep."); }

void CheckPlannerValues(const std::string& pre) {
  auto f = SafetensorsFile::Open(kFixture);
  const AgentConfig cfg = FixtureConfig(*f, pre);
  WorldModel wm(cfg);
  LoadParams(*f, wm.model(), pre);
  LoadParams(*f, wm.policy(), pre);
  LoadParams(*f, wm.target(), pre);
  PlanRollout planner(wm, cfg);
  const std::vector<float> z = F32(*f, pre + "plan.z");
  Mat zm = Eigen::Map<const Mat>(z.data(), 2, cfg.latent_dim);
  const std::vector<float> acts = F32(*f, pre + "plan.actions"), eps = F32(*f, pre + "plan.eps");
  const auto pair = I32(*f, pre + "plan.pair");
  PlanValueInputs in;
  in.actions = acts.data();
  in.eps_final = eps.data();
  in.pair[0] = pair[0];
  in.pair[1] = pair[1];
  std::vector<float> values;
  planner.EstimateValues(zm, in, &values);
  ASSERT_EQ(values.size(), size_t(2 * cfg.num_samples));
  const double worst = Compare("plan.values", values.data(), F32(*f, pre + "plan.values"));
  std::printf("golden planner values%s: worst relative error %.2e\n",
              pre.empty() ? "" : " (episodic)", worst);
}

TEST(AgentGolden, PlannerValuesMatchPyTorch) { CheckPlannerValues(""); }

// Episodic: rewards and the terminal value masked after a predicted termination (the
// fixture has 31% of the samples alive at the end, so both branches are exercised).
TEST(AgentGolden, EpisodicPlannerValuesMatchPyTorch) { CheckPlannerValues("ep."); }
