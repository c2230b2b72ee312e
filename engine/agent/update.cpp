#include "agent/update.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/rng.h"
#include "nn/kernels.h"
#include "nn/ops.h"

namespace iwm::agent {

namespace {
constexpr float kHalfLog2Pi = 0.91893853320467274f;

// rows x cols floats of src copied onto tape t as a data input.
nn::Var Data(nn::Tape& t, const float* src, int rows, int cols) {
  nn::Var v = t.Input(rows, cols);
  std::copy(src, src + size_t(rows) * cols, t.MutableValue(v).data());
  return v;
}

// The row weights of `steps` time slices of B rows on tape t: rho^t / (steps B) per row.
nn::Var RhoRows(nn::Tape& t, int steps, int B, float rho) {
  nn::Var v = t.Input(int64_t(steps) * B, 1);
  nn::Tensor& w = t.MutableValue(v);
  for (int r = 0; r < steps * B; ++r) w(r, 0) = std::pow(rho, float(r / B)) / float(steps * B);
  return v;
}
}  // namespace

Updater::Updater(WorldModel& wm) : wm_(wm), cfg_(wm.cfg()), scale_(cfg_.tau) {
  model_adam_.Resize(wm_.model().size());
  pi_adam_.Resize(wm_.policy().size());
  z_.resize(cfg_.horizon + 1);
  x_.resize(cfg_.horizon);
}

void Updater::DrawNoise(Rng& rng, UpdateNoise* nz) const {
  const int H = cfg_.horizon, B = cfg_.batch_size, A = cfg_.action_dim, K = cfg_.num_q;
  const int M = cfg_.mlp_dim;
  if (cfg_.use_depth && cfg_.shift_pad > 0) {
    nz->shift.resize(size_t(H + 1) * B * 2);
    for (auto& s : nz->shift) s = static_cast<int32_t>(rng.Below(2 * cfg_.shift_pad + 1));
  } else {
    nz->shift.clear();
  }
  auto normals = [&](std::vector<float>& v, size_t n) {
    v.resize(n);
    for (auto& x : v) x = rng.NormalF();
  };
  normals(nz->eps_td, size_t(H) * B * A);
  // A rows x M dropout mask when on, else an empty matrix.
  auto mask = [&](Mat& m, int rows, bool on) {
    m.resize(on ? rows : 0, on ? M : 0);
    if (on) nn::DropoutMask(rng, cfg_.dropout, &m);
  };
  WorldModel::DrawQPair(rng, K, nz->td_pair.data());
  for (Mat& m : nz->mask_td) mask(m, H * B, cfg_.dropout_in_eval && cfg_.dropout > 0);
  nz->mask_val.resize(K);
  for (Mat& m : nz->mask_val) mask(m, H * B, cfg_.dropout > 0);
  normals(nz->eps_pi, size_t(H + 1) * B * A);
  WorldModel::DrawQPair(rng, K, nz->pi_pair.data());
  for (Mat& m : nz->mask_pi) mask(m, (H + 1) * B, cfg_.dropout > 0);
}

float Updater::ClipAndStep(ParamStore& store, nn::AdamMoments& st, float eps, float lr_group1) {
  nn::FloatBuf& g = store.grads();
  if (reducer_ != nullptr) reducer_->Reduce(g.data(), g.size());  // data-parallel mean
  const float norm = static_cast<float>(std::sqrt(nn::SquaredNorm(g.data(), int64_t(g.size()))));
  // The moments are laid out as the store. The clipped gradient is not stored back (the grads
  // keep their pre-clip values until the next ZeroGrad): one memory stream less.
  spans_.clear();
  for (const nn::ParamInfo& info : store.params()) {
    spans_.push_back({store.values().data() + info.offset, g.data() + info.offset, info.offset,
                      int64_t(info.size), info.group == 1 ? lr_group1 : cfg_.lr});
  }
  nn::AdamStep(st, 0.9, 0.999, eps, nn::ClipCoef(norm, cfg_.grad_clip_norm), spans_);
  return norm;
}

// The shift-augmented depth images of the time slices [t0, t0 + steps) on tape_ (an invalid
// Var when blind).
nn::Var Updater::Depth(const UpdateBatch& b, const UpdateNoise& nz, int t0, int steps) {
  if (!cfg_.use_depth) return {};
  const int B = cfg_.batch_size, S = cfg_.image_size, n = steps * B;
  const nn::Var img = tape_.Input(n, S * S);
  nn::ShiftImages(b.depth.data() + size_t(t0) * B * S * S, n, 1, S, S,
                  nz.shift.empty() ? nullptr : nz.shift.data() + size_t(t0) * B * 2, cfg_.shift_pad,
                  tape_.MutableValue(img).data());
  return img;
}

// The step's recording starts here: sg[enc(o_{t+1})] on tape_ without gradient (the
// consistency loss reads it there), then the TD targets from the target Q pair's minimum.
void Updater::TdTargets(const UpdateBatch& b, const UpdateNoise& nz) {
  const int H = cfg_.horizon, B = cfg_.batch_size, A = cfg_.action_dim, L = cfg_.latent_dim;
  const int P = cfg_.prop_dim, n = H * B;
  tape_.Reset();
  tape_.SetGradEnabled(false);
  z_next_ = wm_.Encode(Depth(b, nz, 1, H), Data(tape_, b.prop.data() + size_t(B) * P, n, P));
  tape_.SetGradEnabled(true);
  const Mat& z_next = pi_cache_.Input(n, L) = z_next_.value().map();
  wm_.PolicySample(wm_.pi().Forward(pi_cache_), nz.eps_td.data(), &a_td_, nullptr);
  WorldModel::Concat(z_next, a_td_, &tq_cache_[0].Input(n, L + A));
  const nn::TwoHotSpec th = wm_.two_hot();
  td_y_.resize(n, 1);
  qmin_.resize(n);
  q_vals_.resize(n);
  for (int h = 0; h < 2; ++h) {
    const bool use_mask = nz.mask_td[h].size() > 0;
    tq_cache_[0].ext_mask = use_mask ? &nz.mask_td[h] : nullptr;
    const Mat& logits = wm_.target_q(nz.td_pair[h]).Forward(tq_cache_[0], use_mask);
    nn::DecodeRows(th, logits.data(), n, h == 0 ? qmin_.data() : q_vals_.data());
    if (h == 1)
      for (int r = 0; r < n; ++r) qmin_[r] = std::min(qmin_[r], q_vals_[r]);
  }
  for (int r = 0; r < n; ++r) {
    const float cont = cfg_.episodic ? 1.0f - b.term[r] : 1.0f;
    td_y_(r, 0) = b.reward[r] + cfg_.discount * cont * qmin_[r];
  }
}

// The model step is recorded on a tape (nn/tape.h) of the world model's own blocks
// (MlpBlockOp, ConvStackOp) and losses; Tape::Backward forms every gradient, so a loss or a
// head added here needs no backward pass of its own.

// The latent rollout: z_0 = enc(o_0) (shift-augmented), z_{t+1} = d(z_t, a_t); the heads read
// x_t = [z_t, a_t], t = 0..H-1, stacked time-major.
void Updater::RollOutLatents(const UpdateBatch& b, const UpdateNoise& nz) {
  const int H = cfg_.horizon, B = cfg_.batch_size, A = cfg_.action_dim;
  z_[0] = wm_.Encode(Depth(b, nz, 0, 1), Data(tape_, b.prop.data(), B, cfg_.prop_dim));
  for (int t = 0; t < H; ++t) {
    x_[t] = nn::Concat({z_[t], Data(tape_, b.action.data() + size_t(t) * B * A, B, A)});
    z_[t + 1] = nn::MlpBlockOp(wm_.dynamics(), x_[t], true);
  }
  heads_in_ = nn::StackRows(x_.data(), H);
}

// Consistency: (1/H) sum_t rho^t mean (z_{t+1} - sg[enc(o_{t+1})])^2.
nn::Var Updater::ConsistencyLoss() {
  const int H = cfg_.horizon, B = cfg_.batch_size;
  nn::Var loss;
  float rho_t = 1.0f;
  for (int t = 0; t < H; ++t, rho_t *= cfg_.rho) {
    nn::Var term = nn::Mse(z_[t + 1], nn::SliceRows(z_next_, int64_t(t) * B, B));
    term = nn::Scale(term, rho_t / float(H));
    loss = t == 0 ? term : nn::Add(loss, term);
  }
  return loss;
}

// The rho-weighted two-hot cross-entropy of a head's logits (H x B rows, time-major) against
// targets ([HB, 1]): (1/(HB)) sum_r rho^t(r) CE_r.
nn::Var Updater::TwoHotLoss(nn::Var logits, nn::Var targets) {
  return nn::Sum(nn::Mul(nn::TwoHotCrossEntropy(logits, targets, wm_.two_hot()), rho_rows_));
}

// Reward: two-hot CE of R(z_t, a_t) against r_t.
nn::Var Updater::RewardLoss(const UpdateBatch& b) {
  const int n = cfg_.horizon * cfg_.batch_size;
  return TwoHotLoss(nn::MlpBlockOp(wm_.reward(), heads_in_, true),
                    Data(tape_, b.reward.data(), n, 1));
}

// Value: the mean over the ensemble of each Q_k(z_t, a_t)'s two-hot CE (dropout on) against
// the TD target.
nn::Var Updater::ValueLoss(const UpdateNoise& nz) {
  const int K = cfg_.num_q;
  nn::Var td = Data(tape_, td_y_.data(), int(td_y_.rows()), 1), loss;
  for (int k = 0; k < K; ++k) {
    const bool use_mask = nz.mask_val.size() == size_t(K) && nz.mask_val[k].size() > 0;
    nn::Var q = nn::MlpBlockOp(wm_.q(k), heads_in_, true, use_mask ? &nz.mask_val[k] : nullptr);
    nn::Var term = TwoHotLoss(q, td);
    loss = k == 0 ? term : nn::Add(loss, term);
  }
  return nn::Scale(loss, 1.0f / float(K));
}

// Termination (episodic): BCE with logits of T(z_{t+1}) against term_t, a plain mean over
// H x B (no rho): softplus(x) - x y.
nn::Var Updater::TerminationLoss(const UpdateBatch& b) {
  const int H = cfg_.horizon, n = H * cfg_.batch_size;
  nn::Var lg = nn::MlpBlockOp(wm_.termination(), nn::StackRows(z_.data() + 1, H), true);
  return nn::Mean(nn::Sub(nn::Softplus(lg), nn::Mul(lg, Data(tape_, b.term.data(), n, 1))));
}

// Behaviour cloning through the encoder (bc_encoder, MoDem's pretraining objective): the BC
// loss of the prior rows at t = 0, pi(enc(o_0)) against a_0, also shapes the latent, so z
// keeps what the expert acts on. The policy's parameters get no gradient here (they get the
// same term in PolicyStep): bc_coef / ((H+1) B) sum (tanh(mu) - a)^2.
nn::Var Updater::BcEncoderLoss(const UpdateBatch& b) {
  const int H = cfg_.horizon, B = cfg_.batch_size, A = cfg_.action_dim;
  const int pr = std::min(b.prior_rows, B);
  if (!(cfg_.bc_coef > 0 && cfg_.bc_encoder && pr > 0)) return {};
  nn::Var out = nn::MlpBlockOp(wm_.pi(), nn::SliceRows(z_[0], B - pr, pr), false);
  nn::Var err = nn::Sub(nn::Tanh(nn::SliceCols(out, 0, A)),
                        Data(tape_, b.action.data() + size_t(B - pr) * A, pr, A));
  return nn::Scale(nn::Sum(nn::Square(err)), cfg_.bc_coef / float((H + 1) * B));
}

// The model's losses (tdmpc2.md section 4), each in its own function above, then one
// backward pass of the tape.
void Updater::ModelLosses(const UpdateBatch& b, const UpdateNoise& nz, UpdateStats* s) {
  const int H = cfg_.horizon, B = cfg_.batch_size;
  rho_rows_ = RhoRows(tape_, H, B, cfg_.rho);
  RollOutLatents(b, nz);
  const nn::Var cons = ConsistencyLoss(), rew = RewardLoss(b), val = ValueLoss(nz);
  nn::Var total =
      nn::Add(nn::Add(nn::Scale(cons, cfg_.consistency_coef), nn::Scale(rew, cfg_.reward_coef)),
              nn::Scale(val, cfg_.value_coef));
  s->consistency_loss = cons.value()(0, 0);
  s->reward_loss = rew.value()(0, 0);
  s->value_loss = val.value()(0, 0);
  if (wm_.has_termination()) {
    const nn::Var term = TerminationLoss(b);
    s->termination_loss = term.value()(0, 0);
    total = nn::Add(total, nn::Scale(term, cfg_.termination_coef));
  }
  s->total_loss = total.value()(0, 0);  // the paper's total, without the BC shaping term
  if (const nn::Var bc = BcEncoderLoss(b); bc.valid()) total = nn::Add(total, bc);
  tape_.Backward(total);
}

// Behaviour cloning on the prior-data rows that have an action (t < H): bc_coef x the squared
// error of the mean action tanh(mu) to the stored action, weighted like J (w: rho^t / ((H+1)
// B) per row), so the policy prior starts from the expert where it has data.
nn::Var Updater::BcPolicyLoss(const UpdateBatch& b, nn::Var mu, nn::Var w, UpdateStats* s) {
  const int H = cfg_.horizon, B = cfg_.batch_size, A = cfg_.action_dim, n = (H + 1) * B;
  const int pr = std::min(b.prior_rows, B);
  if (!(cfg_.bc_coef > 0 && pr > 0)) return {};
  nn::Tape& t = pi_tape_;
  const nn::Var act = t.Input(n, A), wbc = t.Input(n, 1);
  nn::Tensor &av = t.MutableValue(act), &wb = t.MutableValue(wbc);
  av.SetZero();
  wb.SetZero();
  for (int r = 0; r < H * B; ++r) {
    if (r % B < B - pr) continue;
    wb(r, 0) = cfg_.bc_coef * w.value()(r, 0);
    std::copy_n(b.action.data() + size_t(r) * A, A, av.row(r));
  }
  const nn::Var err2 = nn::SumRows(nn::Square(nn::Tanh(mu) - act));
  float bc = 0.0f;
  for (int r = 0; r < H * B; ++r)
    if (r % B >= B - pr) bc += err2.value()(r, 0) / float(H * pr * A);
  s->bc_loss = bc;
  return nn::Sum(err2 * wbc);
}

// The policy step (tdmpc2.md section 4) on its own tape: the squashed Gaussian sample
// (nn::SquashedGaussian, the kernel of WorldModel::PolicySample) through the two chosen Q
// heads (dropout on, no parameter gradients; z = sg[z], so their input gradient forms only
// the action columns): J = sum_t rho^t / (H+1) mean_b -(alpha Hs + q / S), Hs = -A * gaussian
// log-prob, plus behaviour cloning on the prior rows (BcPolicyLoss). Tape::Backward forms
// the policy's gradient.
void Updater::PolicyStep(const UpdateBatch& b, const UpdateNoise& nz, UpdateStats* s) {
  const int H = cfg_.horizon, B = cfg_.batch_size, A = cfg_.action_dim, L = cfg_.latent_dim;
  const int n = (H + 1) * B;
  nn::Tape& t = pi_tape_;
  t.Reset();
  const nn::Var z = t.Input(n, L), eps = Data(t, nz.eps_pi.data(), n, A);
  for (int h = 0; h <= H; ++h)
    t.MutableValue(z).map().middleRows(size_t(h) * B, B) = z_[h].value().map();
  // Row weights rho^t / ((H+1) B); the log-prob's constant sum_j (e_j^2 / 2 + log(2 pi) / 2).
  const nn::Var w = RhoRows(t, H + 1, B, cfg_.rho), lp_const = t.Input(n, 1);
  for (int r = 0; r < n; ++r) {
    float c = 0.0f;
    for (int j = 0; j < A; ++j)
      c += 0.5f * nz.eps_pi[size_t(r) * A + j] * nz.eps_pi[size_t(r) * A + j] + kHalfLog2Pi;
    t.MutableValue(lp_const)(r, 0) = c;
  }
  const nn::Var out = nn::MlpBlockOp(wm_.pi(), z, true);
  const nn::Var sample = nn::SquashedGaussian(out, eps, cfg_.log_std_min, cfg_.log_std_max);
  const nn::Var a = nn::SliceCols(sample, 0, A), log_std = nn::SliceCols(sample, A, A);
  const nn::Var x = nn::Concat({z, a});
  nn::Var q[2];
  for (int h = 0; h < 2; ++h) {
    const Mat* mask = nz.mask_pi[h].size() > 0 ? &nz.mask_pi[h] : nullptr;
    q[h] = nn::TwoHotDecode(nn::MlpBlockOp(wm_.q(nz.pi_pair[h]), x, false, mask), wm_.two_hot());
  }
  const nn::Var qm = nn::Scale(q[0] + q[1], 0.5f);
  float range = scale_.Range(qm.value().data(), B);
  if (reducer_ != nullptr) {  // data-parallel: every copy steps with the mean range
    double sum = range;
    reducer_->Sum(&sum, 1);
    range = float(sum / reducer_->copies());
  }
  scale_.Step(range);
  const float S = scale_.value();
  // Hs = -A * sum_j (-e_j^2 / 2 - log sigma_j - log 2pi / 2).
  const nn::Var hs = nn::Scale(nn::SumRows(log_std) + lp_const, float(A));
  const nn::Var per_row = nn::Scale(hs, cfg_.entropy_coef) + nn::Scale(qm, 1.0f / S);
  const nn::Var J = nn::Scale(nn::Sum(per_row * w), -1.0f);
  s->pi_loss = J.value()(0, 0);
  s->pi_scale = S;
  s->pi_entropy = s->pi_scaled_entropy = s->q_mean = 0.0f;
  for (int r = 0; r < n; ++r) {  // the entropy of the squashed action: tanh's log-det added
    float corr = 0.0f;
    for (int j = 0; j < A; ++j) {
      const float aj = a.value()(r, j);
      corr += std::log(std::max(1.0f - aj * aj, 0.0f) + 1e-6f);
    }
    s->pi_entropy += (hs.value()(r, 0) / float(A) + corr) / n;
    s->pi_scaled_entropy += hs.value()(r, 0) / n;
    s->q_mean += qm.value()(r, 0) / n;
  }
  wm_.policy().ZeroGrad();
  const nn::Var bc = BcPolicyLoss(b, nn::SliceCols(out, 0, A), w, s);
  t.Backward(bc.valid() ? nn::Add(J, bc) : J);
  if (keep_grads_) last_pi_grad_.assign(wm_.policy().grads().begin(), wm_.policy().grads().end());
  s->pi_grad_norm = ClipAndStep(wm_.policy(), pi_adam_, 1e-5f, cfg_.lr);
}

UpdateStats Updater::Step(const UpdateBatch& b, const UpdateNoise& nz) {
  const int H = cfg_.horizon, B = cfg_.batch_size;
  IWM_CHECK(b.reward.size() == size_t(H) * B, "agent:update: batch has ", b.reward.size(),
            " rewards (expected ", H * B, ")");
  UpdateStats s;
  TdTargets(b, nz);
  s.td_target_mean = td_y_.mean();
  wm_.model().ZeroGrad();
  ModelLosses(b, nz, &s);
  if (keep_grads_) last_model_grad_.assign(wm_.model().grads().begin(), wm_.model().grads().end());
  s.grad_norm = ClipAndStep(wm_.model(), model_adam_, 1e-8f, cfg_.lr * cfg_.enc_lr_scale);
  PolicyStep(b, nz, &s);
  // Polyak update of the target Q ensemble.
  nn::FloatBuf& tv = wm_.target().values();
  nn::PolyakAverage(tv.data(), wm_.model().values().data() + wm_.q_offset(), int64_t(tv.size()),
                    cfg_.tau);
  return s;
}

double Updater::Flops() const {
  // Counted as computed: forward MACs, weight gradients (= forward MACs) and input gradients
  // except where the input is data (conv layer 0, the first layer of h_prop and of pi, whose
  // input gradients are never formed).
  const int H = cfg_.horizon, B = cfg_.batch_size, K = cfg_.num_q;
  WorldModel& wm = wm_;
  auto first = [](const MlpBlock& m) { return double(m.layers()[0].in) * m.layers()[0].out; };
  const double E = double(wm.EncoderMacs()), D = double(wm.dynamics().Macs());
  const double R = double(wm.reward().Macs()), Q = double(wm.q(0).Macs());
  const double P = double(wm.pi().Macs());
  const double T = wm.has_termination() ? double(wm.termination().Macs()) : 0.0;
  const double enc_data =
      (cfg_.use_depth ? double(wm.depth().LayerMacs(0)) : 0.0) + first(wm.prop());
  double macs = double(H) * B * (E + P + 2 * Q);                   // TD targets
  const double fwd = B * E + double(H) * B * (D + R + K * Q + T);  // online forward
  macs += 3.0 * fwd - B * enc_data;                                // + weight and input grads
  // Policy step: pi forward + backward, two Q heads forward and input gradients, where only
  // the action columns of the first layer's input gradient are formed.
  const double q_first_z = double(cfg_.latent_dim) * wm.q(0).layers()[0].out;
  macs += double(H + 1) * B * (3.0 * P - first(wm.pi()) + 2.0 * (2.0 * Q - q_first_z));
  return 2.0 * macs;
}

}  // namespace iwm::agent
