#include "agent/world_model.h"

#include <cmath>

#include "core/error.h"
#include "core/rng.h"
#include "nn/ops.h"

namespace iwm::agent {

namespace {
std::vector<nn::LayerSpec> Head(int in, int mid, int out, bool ln_last, Act last) {
  return {{in, mid, true, Act::kMish}, {mid, mid, true, Act::kMish}, {mid, out, ln_last, last}};
}
}  // namespace

WorldModel::WorldModel(const AgentConfig& cfg) : cfg_(cfg) {
  cfg_.Validate();
  const int L = cfg_.latent_dim, A = cfg_.action_dim, M = cfg_.mlp_dim, E = cfg_.enc_dim;
  const int g = cfg_.simnorm_dim;
  // F: the conv feature size for this image size (also used by the blind model, so that
  // both models have the same h_prop and h_fuse).
  feat_ = cfg_.DepthFeatureDim();
  if (cfg_.use_depth)
    depth_.Create(&model_, "encoder.depth.", nn::ConvStack::Encoder(cfg_.num_channels),
                  cfg_.image_size, cfg_.image_size, g, 1);
  prop_.Create(&model_, "encoder.prop.",
               {{cfg_.prop_dim, E, true, Act::kMish}, {E, feat_, true, Act::kSimNorm}}, g, 1);
  fuse_.Create(&model_, "encoder.fuse.",
               {{feat_, E, true, Act::kMish}, {E, L, true, Act::kSimNorm}}, g, 1);
  enc_size_ = model_.params().back().offset + model_.params().back().size;
  dyn_.Create(&model_, "dynamics.", Head(L + A, M, L, true, Act::kSimNorm), g);
  const std::vector<nn::LayerSpec> bins = Head(L + A, M, cfg_.num_bins, false, Act::kNone);
  rew_.Create(&model_, "reward.", bins, g);
  if (cfg_.episodic) term_.Create(&model_, "termination.", Head(L, M, 1, false, Act::kNone), g);
  q_offset_ = model_.size();  // next offset (a multiple of 16): the first Q parameter
  q_.resize(cfg_.num_q);
  tq_.resize(cfg_.num_q);
  for (int k = 0; k < cfg_.num_q; ++k) {
    q_[k].Create(&model_, "q." + std::to_string(k) + ".", bins, g);
    tq_[k].Create(&target_, "target_q." + std::to_string(k) + ".", bins, g);
  }
  pi_.Create(&policy_, "pi.", Head(L, M, 2 * A, false, Act::kNone), g);
  model_.Allocate();
  policy_.Allocate();
  target_.Allocate();
}

void WorldModel::Init(uint64_t seed) {
  Rng rng(seed, 0x1417);
  if (cfg_.use_depth) depth_.Init(rng);
  prop_.Init(rng, false);
  fuse_.Init(rng, false);
  dyn_.Init(rng, false);
  rew_.Init(rng, true);
  for (auto& q : q_) q.Init(rng, true);
  pi_.Init(rng, false);
  if (cfg_.episodic) term_.Init(rng, false);  // drawn last: non-episodic inits unchanged
  std::copy(model_.values().begin() + q_offset_, model_.values().end(), target_.values().begin());
}

int64_t WorldModel::NumLearnable() const {
  int64_t n = 0;
  for (const ParamStore* st : {&model_, &policy_})
    for (const auto& p : st->params()) n += static_cast<int64_t>(p.size);
  return n;
}

int64_t WorldModel::EncoderMacs() const {
  return (cfg_.use_depth ? depth_.Macs() : 0) + prop_.Macs() + fuse_.Macs();
}

nn::Var WorldModel::Encode(nn::Var depth, nn::Var prop) {
  IWM_CHECK(depth.valid() == cfg_.use_depth, "WorldModel: depth input ",
            depth.valid() ? "given to a blind model" : "missing for a depth model");
  nn::Var feat = nn::MlpBlockOp(prop_, prop, true);
  if (cfg_.use_depth) feat = nn::Add(nn::ConvStackOp(depth_, depth), feat);
  return nn::MlpBlockOp(fuse_, feat, true);
}

void WorldModel::PolicySample(const Mat& out, const float* eps, Mat* a, Mat* log_std) const {
  a->resize(out.rows(), cfg_.action_dim);
  if (log_std) log_std->resize(out.rows(), cfg_.action_dim);
  nn::SquashedGaussianForward(out.data(), eps, out.rows(), cfg_.action_dim, cfg_.log_std_min,
                              cfg_.log_std_max, a->data(), log_std ? log_std->data() : nullptr,
                              cfg_.action_dim);
}

WorldModel::Rollout WorldModel::RollOut(const Mat& z0, const std::vector<Mat>& actions) {
  const int n = static_cast<int>(z0.rows()), L = latent(), A = cfg_.action_dim;
  IWM_CHECK(z0.cols() == L, "agent.model:rollout: z has ", z0.cols(), " columns (expected ", L,
            ")");
  Rollout r;
  r.latents.push_back(z0);
  MlpBlockCache dc, rc;
  for (size_t t = 0; t < actions.size(); ++t) {
    const Mat& a = actions[t];
    IWM_CHECK(a.rows() == n && a.cols() == A, "agent.model:rollout: actions[", t + 1, "] is ",
              a.rows(), " x ", a.cols(), " (expected ", n, " x ", A, ")");
    Concat(r.latents.back(), a, &dc.Input(n, L + A));
    rc.Input(n, L + A) = dc.a[0];
    const Mat& logits = rew_.Forward(rc);
    std::vector<float> rew(n);
    nn::DecodeRows(two_hot(), logits.data(), n, rew.data());
    r.rewards.push_back(std::move(rew));
    r.latents.push_back(dyn_.Forward(dc));
  }
  return r;
}

void WorldModel::Concat(const Mat& z, const Mat& a, Mat* x) {
  x->resize(z.rows(), z.cols() + a.cols());
  x->leftCols(z.cols()) = z;
  x->rightCols(a.cols()) = a;
}

void WorldModel::DrawQPair(Rng& rng, int K, int* pair) {
  pair[0] = static_cast<int>(rng.Below(K));
  pair[1] = static_cast<int>(rng.Below(K - 1));
  if (pair[1] >= pair[0]) ++pair[1];
}

}  // namespace iwm::agent
