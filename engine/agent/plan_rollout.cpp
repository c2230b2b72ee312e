#include "agent/plan_rollout.h"

#include <algorithm>
#include <cmath>

#include "agent/planner.h"
#include "core/rng.h"

namespace iwm::agent {

PlanRollout::PlanRollout(WorldModel& wm, const AgentConfig& cfg) : wm_(wm), cfg_(cfg) {}

void PlanRollout::Resize(int n) {
  if (n == n_env_) return;
  const int H = cfg_.horizon, A = cfg_.action_dim, S = cfg_.num_samples;
  const int P = cfg_.num_pi_trajs;
  n_env_ = n;
  prev_mean_.assign(size_t(n) * H * A, 0.0f);
  mean_.assign(size_t(n) * H * A, 0.0f);
  std_.assign(size_t(n) * H * A, 0.0f);
  acts_.assign(H, Mat(n * S, A));
  pi_acts_.assign(H, Mat(n * P, A));
  values_.assign(size_t(n) * S, 0.0f);
  qtmp_.assign(size_t(n) * S, 0.0f);
  qtmp2_.assign(size_t(n) * S, 0.0f);
  alive_.assign(size_t(n) * S, 1.0f);
  idx_.assign(S, 0);
  eps_.resize(n * S, A);
}

int PlanRollout::Begin(const Mat& z) {
  CheckLatents(z, cfg_.latent_dim);
  Resize(static_cast<int>(z.rows()));
  return n_env_;
}

// Layer 0 of a [z, a] head at t = 0, where the S samples of an env share z: W_z z + b once
// per env, plus W_a a per sample (saves (S - 1) L M multiply-adds per env and head).
void PlanRollout::SharedFirstLayer(const MlpBlock& m, MlpBlockCache& c, const Mat& z_env,
                                   int rows) {
  const int L = cfg_.latent_dim, A = cfg_.action_dim, S = cfg_.num_samples;
  const int out = m.first_out();
  nn::MatMap W(m.store()->Value(m.ids()[0].w), out, L + A);
  nn::VecMap b(m.store()->Value(m.ids()[0].b), out);
  hz_.resize(z_env.rows(), out);
  nn::MatMulABt(int(z_env.rows()), out, L, z_env.data(), L, W.data(), L + A, 0.0f, hz_.data(), out);
  hz_.rowwise() += b.transpose();
  Mat& h = m.Layer0Output(c, rows);
  nn::MatMulABt(rows, out, A, acts_[0].data(), A, W.data() + L, L + A, 0.0f, h.data(), out);
  for (int r = 0; r < rows; ++r) h.row(r) += hz_.row(r / S);
}

void PlanRollout::Rollout(const Mat& z_env, int rows, const int pair[2], const float* eps_final) {
  const int H = cfg_.horizon, L = cfg_.latent_dim, A = cfg_.action_dim;
  const nn::TwoHotSpec th = wm_.two_hot();
  std::fill(values_.begin(), values_.begin() + rows, 0.0f);
  // Episodic: alive_[r] drops to 0 once T(z_{t+1}) says terminated (logit > 0, i.e.
  // sigmoid > 0.5); later rewards and the terminal value are masked (tdmpc2.md 5.4b).
  const bool episodic = wm_.has_termination();
  if (episodic) std::fill(alive_.begin(), alive_.begin() + rows, 1.0f);
  float disc = 1.0f;
  for (int t = 0; t < H; ++t) {
    const bool first = t == 0;
    if (first) {
      SharedFirstLayer(wm_.dynamics(), dyn_c_, z_env, rows);
      SharedFirstLayer(wm_.reward(), rew_c_, z_env, rows);
    } else {
      Mat& x = dyn_c_.Input(rows, L + A);
      x.leftCols(L) = z_;
      x.rightCols(A) = acts_[t].topRows(rows);
      rew_c_.Input(rows, L + A) = x;
    }
    const Mat& rl = wm_.reward().Forward(rew_c_, false, first);
    nn::DecodeRows(th, rl.data(), rows, qtmp_.data());
    if (episodic) {
      for (int r = 0; r < rows; ++r) values_[r] += disc * alive_[r] * qtmp_[r];
    } else {
      for (int r = 0; r < rows; ++r) values_[r] += disc * qtmp_[r];
    }
    z_ = wm_.dynamics().Forward(dyn_c_, false, first);
    if (episodic) {
      term_c_.Input(rows, L) = z_;
      const Mat& tl = wm_.termination().Forward(term_c_);
      for (int r = 0; r < rows; ++r)
        if (tl(r, 0) > 0.0f) alive_[r] = 0.0f;
    }
    disc *= cfg_.discount;
  }
  pi_c_.Input(rows, L) = z_;
  wm_.PolicySample(wm_.pi().Forward(pi_c_), eps_final, &a_h_, nullptr);
  WorldModel::Concat(z_, a_h_, &q_c_.Input(rows, L + A));
  for (int h = 0; h < 2; ++h) {
    const bool use_mask = mask_rng_ != nullptr;
    if (use_mask) {
      q_c_.mask.resize(rows, cfg_.mlp_dim);
      nn::DropoutMask(*mask_rng_, cfg_.dropout, &q_c_.mask);
    }
    const Mat& ql = wm_.q(pair[h]).Forward(q_c_, use_mask);
    nn::DecodeRows(th, ql.data(), rows, h == 0 ? qtmp_.data() : qtmp2_.data());
  }
  for (int r = 0; r < rows; ++r) qtmp_[r] = 0.5f * (qtmp_[r] + qtmp2_[r]);
  for (int r = 0; r < rows; ++r) {
    const float g = values_[r] + disc * (episodic ? alive_[r] : 1.0f) * qtmp_[r];
    values_[r] = std::isnan(g) ? 0.0f : g;
  }
}

void PlanRollout::EstimateValues(const Mat& z, const PlanValueInputs& in,
                                 std::vector<float>* values) {
  const int H = cfg_.horizon, A = cfg_.action_dim, S = cfg_.num_samples;
  const int n = static_cast<int>(z.rows()), rows = n * S;
  Resize(n);
  for (int t = 0; t < H; ++t)
    acts_[t] = Eigen::Map<const Mat>(in.actions + size_t(t) * rows * A, rows, A);
  Rollout(z, rows, in.pair, in.eps_final);
  values->assign(values_.begin(), values_.begin() + rows);
}

void PlanRollout::DrawPriorTrajectories(const Mat& z, Rng& rng) {
  const int H = cfg_.horizon, A = cfg_.action_dim, L = cfg_.latent_dim, P = cfg_.num_pi_trajs;
  const int n = n_env_;
  if (P == 0) return;
  zp_.resize(n * P, L);
  for (int e = 0; e < n; ++e)
    for (int p = 0; p < P; ++p) zp_.row(e * P + p) = z.row(e);
  for (int t = 0; t < H; ++t) {
    prior_pi_c_.Input(n * P, L) = zp_;
    const Mat& po = wm_.pi().Forward(prior_pi_c_);
    for (int i = 0; i < n * P * A; ++i) eps_.data()[i] = rng.NormalF();
    wm_.PolicySample(po, eps_.data(), &pi_acts_[t], nullptr);
    if (t + 1 < H) {
      WorldModel::Concat(zp_, pi_acts_[t], &prior_dyn_c_.Input(n * P, L + A));
      zp_ = wm_.dynamics().Forward(prior_dyn_c_);
    }
  }
}

void PlanRollout::StartSearch(const uint8_t* t0) {
  const int H = cfg_.horizon, A = cfg_.action_dim, S = cfg_.num_samples, P = cfg_.num_pi_trajs;
  const int n = n_env_;
  for (int e = 0; e < n; ++e) {
    float* m = mean_.data() + size_t(e) * H * A;
    const float* pm = prev_mean_.data() + size_t(e) * H * A;
    std::fill(m, m + H * A, 0.0f);
    if (!t0[e])
      for (int t = 0; t + 1 < H; ++t)
        for (int j = 0; j < A; ++j) m[t * A + j] = pm[(t + 1) * A + j];
  }
  std::fill(std_.begin(), std_.end(), cfg_.max_std);
  for (int t = 0; t < H; ++t)
    for (int e = 0; e < n; ++e)
      for (int p = 0; p < P; ++p) acts_[t].row(e * S + p) = pi_acts_[t].row(e * P + p);
}

void PlanRollout::SampleGaussian(Rng& rng) {
  const int H = cfg_.horizon, A = cfg_.action_dim, S = cfg_.num_samples, P = cfg_.num_pi_trajs;
  for (int t = 0; t < H; ++t)
    for (int e = 0; e < n_env_; ++e) {
      const float* m = mean_.data() + (size_t(e) * H + t) * A;
      const float* sd = std_.data() + (size_t(e) * H + t) * A;
      for (int s = P; s < S; ++s) {
        float* a = acts_[t].row(e * S + s).data();
        for (int j = 0; j < A; ++j) a[j] = std::clamp(m[j] + sd[j] * rng.NormalF(), -1.0f, 1.0f);
      }
    }
}

void PlanRollout::SampleUniform(Rng& rng) {
  const int H = cfg_.horizon, A = cfg_.action_dim, S = cfg_.num_samples, P = cfg_.num_pi_trajs;
  for (int t = 0; t < H; ++t)
    for (int e = 0; e < n_env_; ++e) {
      for (int p = 0; p < P; ++p) acts_[t].row(e * S + p) = pi_acts_[t].row(e * P + p);
      for (int s = P; s < S; ++s) {
        float* a = acts_[t].row(e * S + s).data();
        for (int j = 0; j < A; ++j) a[j] = 2.0f * rng.UniformF() - 1.0f;
      }
    }
}

void PlanRollout::Evaluate(const Mat& z, Rng& rng) {
  const int K = cfg_.num_q, rows = n_env_ * cfg_.num_samples;
  for (int i = 0; i < rows * cfg_.action_dim; ++i) eps_.data()[i] = rng.NormalF();
  int pair[2];
  WorldModel::DrawQPair(rng, K, pair);
  mask_rng_ = cfg_.dropout_in_eval && cfg_.dropout > 0 ? &rng : nullptr;
  Rollout(z, rows, pair, eps_.data());
  mask_rng_ = nullptr;
}

const int* PlanRollout::TopCandidates(int e, int k) {
  const int S = cfg_.num_samples;
  const float* v = values(e);
  for (int s = 0; s < S; ++s) idx_[s] = s;
  std::partial_sort(idx_.begin(), idx_.begin() + k, idx_.end(),
                    [&](int a, int b) { return v[a] > v[b] || (v[a] == v[b] && a < b); });
  return idx_.data();
}

void PlanRollout::RefitSearch(int e, const int* idx, const float* w, int k) {
  const int H = cfg_.horizon, A = cfg_.action_dim, S = cfg_.num_samples;
  for (int t = 0; t < H; ++t) {
    const Mat& acts = acts_[t];
    float* m = search_mean(e) + t * A;
    float* sd = search_std(e) + t * A;
    for (int j = 0; j < A; ++j) {
      float mu = 0.0f;
      for (int i = 0; i < k; ++i) mu += w[i] * acts(e * S + idx[i], j);
      float var = 0.0f;
      for (int i = 0; i < k; ++i) {
        const float d = acts(e * S + idx[i], j) - mu;
        var += w[i] * d * d;
      }
      m[j] = mu;
      sd[j] = std::clamp(std::sqrt(var), cfg_.min_std, cfg_.max_std);
    }
  }
}

void PlanRollout::FinishSearch() {
  const int H = cfg_.horizon, A = cfg_.action_dim;
  std::copy(mean_.begin(), mean_.end(), prev_mean_.begin());
  double sd_sum = 0.0;
  for (int e = 0; e < n_env_; ++e)
    for (int j = 0; j < A; ++j) sd_sum += std_[size_t(e) * H * A + j];
  last_std_ = float(sd_sum / double(n_env_ * A));
}

void GaussianSearchPlanner::Plan(const Mat& z, const uint8_t* t0, bool eval, Rng& rng, float* out) {
  const int n = ro_.Begin(z);
  ro_.DrawPriorTrajectories(z, rng);
  ro_.StartSearch(t0);
  for (int it = 0; it < cfg_.iterations; ++it) {
    ro_.SampleGaussian(rng);
    ro_.Evaluate(z, rng);
    for (int e = 0; e < n; ++e) Refit(e, it + 1 == cfg_.iterations, eval, rng, out);
  }
  ro_.FinishSearch();
}

double GaussianSearchPlanner::FlopsPerCall(int n) const {
  return 2.0 * (ro_.PriorMacs(n) + cfg_.iterations * ro_.EvaluateMacs(n));
}

double PlanRollout::PriorMacs(int n) const {
  const int H = cfg_.horizon, P = cfg_.num_pi_trajs;
  const double D = double(wm_.dynamics().Macs()), Pm = double(wm_.pi().Macs());
  return double(n) * P * (H * Pm + (H - 1) * D);
}

double PlanRollout::EvaluateMacs(int n) const {
  const int H = cfg_.horizon, S = cfg_.num_samples;
  const double D = double(wm_.dynamics().Macs()), R = double(wm_.reward().Macs());
  const double Q = double(wm_.q(0).Macs()), Pm = double(wm_.pi().Macs());
  const double T = wm_.has_termination() ? double(wm_.termination().Macs()) : 0.0;
  // t = 0: the z part of the first layer of d and R once per env (SharedFirstLayer).
  const int L = cfg_.latent_dim, M = wm_.dynamics().first_out(), MR = wm_.reward().first_out();
  const double shared = double(n) * (S - 1) * L * (double(M) + MR);
  return double(n) * S * (H * (R + D + T) + Pm + 2 * Q) - shared;
}

}  // namespace iwm::agent
