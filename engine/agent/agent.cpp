#include "agent/agent.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/thread_pool.h"

namespace iwm::agent {

namespace {
// One depth pixel (metres) -> its 16-bit code. Invalid depth means one thing end to end:
// the camera writes 0 where it has no measurement (as a RealSense D435 does: out of range,
// dropped by the noise model, no surface), and a NaN may also arrive; both read as "no
// return", i.e. depth_max_m (code 65535), never as the nearest depth.
uint16_t DepthCode(float d, float lo, float inv) {
  const float v = (d > 0.0f) ? std::clamp((d - lo) * inv, 0.0f, 1.0f) : 1.0f;  // NaN: false
  return static_cast<uint16_t>(std::lround(v * 65535.0f));
}
}  // namespace

Agent::Agent(const AgentConfig& cfg)
    : cfg_(cfg), rng_act_(cfg.seed, 101), rng_update_(cfg.seed, 202) {
  cfg_.Validate();
  wm_ = std::make_unique<WorldModel>(cfg_);
  wm_->Init(cfg_.seed);
  updater_ = std::make_unique<Updater>(*wm_);
  planner_ = MakePlanner(cfg_.planner, *wm_, cfg_);
  policy_ = MakePlanner("policy", *wm_, cfg_);
  enc_tape_.SetGradEnabled(false);
  buffer_ = std::make_unique<ReplayBuffer>(cfg_.buffer_capacity, cfg_.image_size, cfg_.use_depth,
                                           cfg_.prop_dim, cfg_.action_dim);
  prop_mean_.assign(cfg_.prop_dim, 0.0);
  prop_m2_.assign(cfg_.prop_dim, 0.0);
}

namespace {
// Welford: entries x (n rows of P) into (count, mean, m2).
void AddMoments(const float* x, int n, int P, int64_t* count, std::vector<double>* mean,
                std::vector<double>* m2) {
  for (int e = 0; e < n; ++e) {
    ++*count;
    const double inv = 1.0 / double(*count);
    for (int j = 0; j < P; ++j) {
      const double v = x[size_t(e) * P + j];
      const double d = v - (*mean)[j];
      (*mean)[j] += d * inv;
      (*m2)[j] += d * (v - (*mean)[j]);
    }
  }
}
}  // namespace

void Agent::AddPropStats(const float* prop, int n) {
  if (!cfg_.obs_norm) return;
  AddMoments(prop, n, cfg_.prop_dim, &prop_n_, &prop_mean_, &prop_m2_);
  if (sync_stats_) AddMoments(prop, n, cfg_.prop_dim, &pending_.n, &pending_.mean, &pending_.m2);
}

void Agent::SetReducer(GradientReducer* reducer) {
  updater_->set_reducer(reducer);
  const bool was = sync_stats_;
  sync_stats_ = reducer != nullptr;
  // A loaded data-parallel checkpoint brings its own split (RestorePropStats); otherwise
  // every copy starts from what it has, and the copies must have the same (a fresh agent
  // has none).
  if (sync_stats_ && !was && synced_.mean.empty()) {
    synced_ = {prop_n_, prop_mean_, prop_m2_};
    pending_ = {0, std::vector<double>(cfg_.prop_dim, 0.0),
                std::vector<double>(cfg_.prop_dim, 0.0)};
  }
  if (!sync_stats_) synced_ = pending_ = Moments{};
}

// Every copy's pending entries as sums about the synced mean (the same origin on every
// copy): count, sum (x - o), sum (x - o)^2; added over the copies and merged into the synced
// statistics (Chan et al.'s pairwise update). The same arithmetic on the same sums gives
// the same bits on every copy.
void Agent::SyncPropStats() {
  const int P = cfg_.prop_dim;
  std::vector<double>& v = sync_sums_;  // sized once: no allocation per update
  v.resize(1 + 2 * size_t(P));
  const double pn = double(pending_.n);
  v[0] = pn;
  for (int j = 0; j < P; ++j) {
    const double d = pending_.mean[j] - synced_.mean[j];
    v[1 + j] = pn * d;
    v[1 + P + j] = pending_.m2[j] + pn * d * d;
  }
  updater_->reducer()->Sum(v.data(), v.size());
  const double nb = v[0];
  if (nb > 0) {
    const double na = double(synced_.n), n = na + nb;
    for (int j = 0; j < P; ++j) {
      const double d = v[1 + j] / nb;  // the pending mean minus the synced one
      const double m2b = std::max(v[1 + P + j] - nb * d * d, 0.0);
      synced_.mean[j] += d * nb / n;
      synced_.m2[j] += m2b + d * d * na * nb / n;
    }
    synced_.n += int64_t(nb);
  }
  prop_n_ = synced_.n;
  prop_mean_ = synced_.mean;
  prop_m2_ = synced_.m2;
  pending_.n = 0;
  std::fill(pending_.mean.begin(), pending_.mean.end(), 0.0);
  std::fill(pending_.m2.begin(), pending_.m2.end(), 0.0);
}

std::vector<double> Agent::prop_std() const {
  std::vector<double> sd(cfg_.prop_dim, 0.0);
  if (prop_n_ > 1)
    for (int j = 0; j < cfg_.prop_dim; ++j) sd[j] = std::sqrt(prop_m2_[j] / double(prop_n_));
  return sd;
}

void Agent::NormalizeRows(float* prop, int rows) const {
  if (!cfg_.obs_norm || prop_n_ == 0) return;
  const int P = cfg_.prop_dim;
  const std::vector<double> sd = prop_std();
  float mean[256], inv[256];
  IWM_CHECK(P <= 256, "iwm.agent: obs_norm supports prop_dim <= 256 (got ", P, ")");
  for (int j = 0; j < P; ++j) {
    mean[j] = float(prop_mean_[j]);
    inv[j] = float(1.0 / (sd[j] + 1e-4));
  }
  const float c = cfg_.obs_norm_clip;
  for (int r = 0; r < rows; ++r) {
    float* x = prop + size_t(r) * P;
    for (int j = 0; j < P; ++j) x[j] = std::clamp((x[j] - mean[j]) * inv[j], -c, c);
  }
}

void Agent::PropToInput(const float* prop, int n, float* input) const {
  std::copy(prop, prop + size_t(n) * cfg_.prop_dim, input);
  NormalizeRows(input, n);
}

void Agent::Reconfigure(const Json& changes) {
  static const char* kPlanner[] = {"mpc",        "eval_mpc",     "iterations",  "num_samples",
                                   "num_elites", "num_pi_trajs", "temperature", "min_std",
                                   "max_std",    "planner"};
  static const char* kOther[] = {"bc_coef",      "prior_ratio", "lr",
                                 "entropy_coef", "seed_steps",  "threads"};
  IWM_CHECK(changes.is_object(), "agent:configure: expected a table of options (got ",
            changes.type_name(), ")");
  auto listed = [](const auto& keys, const std::string& k) {
    return std::find(std::begin(keys), std::end(keys), k) != std::end(keys);
  };
  bool planner = false;
  for (auto it = changes.begin(); it != changes.end(); ++it) {
    const bool p = listed(kPlanner, it.key());
    planner = planner || p;
    IWM_CHECK(p || listed(kOther, it.key()), "agent:configure: option '", it.key(),
              "' cannot change on a live agent "
              "(expected one of mpc, eval_mpc, iterations, num_samples, num_elites, num_pi_trajs, "
              "temperature, min_std, max_std, planner, bc_coef, prior_ratio, lr, entropy_coef, "
              "seed_steps, threads)");
  }
  Json j = cfg_.ToJson();
  for (auto it = changes.begin(); it != changes.end(); ++it) j[it.key()] = it.value();
  const AgentConfig next = AgentConfig::FromJson(j);  // types and ranges checked here
  cfg_ = next;
  updater_->set_config(cfg_);
  if (planner) planner_ = MakePlanner(cfg_.planner, *wm_, cfg_);
}

int Agent::Threads() const { return cfg_.threads > 0 ? cfg_.threads : GlobalThreads(); }

void Agent::DepthToCodes(const float* d, int n, uint16_t* codes) const {
  const size_t m = size_t(n) * cfg_.image_size * cfg_.image_size;
  const float lo = cfg_.depth_min_m, inv = 1.0f / (cfg_.depth_max_m - cfg_.depth_min_m);
  for (size_t i = 0; i < m; ++i) codes[i] = DepthCode(d[i], lo, inv);
}

void Agent::DepthToInput(const float* d, int n, float* input) const {
  const size_t m = size_t(n) * cfg_.image_size * cfg_.image_size;
  const float lo = cfg_.depth_min_m, inv = 1.0f / (cfg_.depth_max_m - cfg_.depth_min_m);
  for (size_t i = 0; i < m; ++i) input[i] = DepthCodeToInput(DepthCode(d[i], lo, inv));
}

void Agent::CheckObs(const char* fname, const float* depth, const float* prop, int n) const {
  IWM_CHECK(n >= 1, fname, ": need at least one observation (got ", n, ")");
  IWM_CHECK(!cfg_.use_depth || depth != nullptr, fname,
            ": depth missing (the agent was built with use_depth = true)");
  for (int i = 0; i < n * cfg_.prop_dim; ++i)
    IWM_CHECK(std::isfinite(prop[i]), fname, ": prop[", i / cfg_.prop_dim + 1, "][",
              i % cfg_.prop_dim + 1, "] is not finite (got ", prop[i], ")");
  if (depth) {
    const size_t m = size_t(n) * cfg_.image_size * cfg_.image_size;
    for (size_t i = 0; i < m; ++i)
      IWM_CHECK(!std::isinf(depth[i]), fname, ": depth pixel ", i, " is infinite");
  }
}

void Agent::Encode(const float* depth, const float* prop, int n, Mat* z) {
  CheckObs("agent.model:encode", depth, prop, n);
  ThreadScope ts(Threads());
  nn::Tape& t = enc_tape_;  // grad-disabled: the inference path, no allocation once warm
  t.Reset();
  nn::Var img;
  if (cfg_.use_depth) {
    img = t.Input(n, cfg_.image_size * cfg_.image_size);
    DepthToInput(depth, n, t.MutableValue(img).data());
  }
  const nn::Var q = t.Input(n, cfg_.prop_dim);
  PropToInput(prop, n, t.MutableValue(q).data());
  *z = wm_->Encode(img, q).value().map();
}

void Agent::Act(const float* depth, const float* prop, int n, bool eval, float* out,
                const uint8_t* first, Planner* planner) {
  CheckObs("agent:act", depth, prop, n);
  const int A = cfg_.action_dim;
  if (static_cast<int>(t0_.size()) < n) t0_.resize(n, 1);
  if (first)
    for (int e = 0; e < n; ++e) t0_[e] = t0_[e] || first[e];
  if (!planner && !eval && env_steps_ < cfg_.seed_steps) {
    for (int i = 0; i < n * A; ++i) out[i] = static_cast<float>(rng_act_.Uniform(-1.0, 1.0));
  } else {
    Encode(depth, prop, n, &z_);
    ThreadScope ts(Threads());
    if (!planner) planner = (eval ? cfg_.eval_mpc : cfg_.mpc) ? planner_.get() : policy_.get();
    planner->Plan(z_, t0_.data(), eval, rng_act_, out);
  }
  std::fill(t0_.begin(), t0_.begin() + n, 0);
}

void Agent::Observe(const float* depth, const float* prop, int n, const float* action,
                    const float* reward, const float* term, const uint8_t* first, const int* envs,
                    bool prior) {
  CheckObs("agent:observe", depth, prop, n);
  const int A = cfg_.action_dim, S2 = cfg_.image_size * cfg_.image_size;
  for (int e = 0; e < n; ++e) {
    if (first[e]) continue;
    for (int j = 0; j < A; ++j)
      IWM_CHECK(std::isfinite(action[e * A + j]), "agent:observe: action[", e + 1, "][", j + 1,
                "] is not finite (got ", action[e * A + j], ")");
    IWM_CHECK(std::isfinite(reward[e]), "agent:observe: reward[", e + 1, "] is not finite (got ",
              reward[e], ")");
    if (term) {
      IWM_CHECK(term[e] == 0.0f || term[e] == 1.0f, "agent:observe: term[", e + 1,
                "] must be 0 or 1 (got ", term[e], ")");
      // tdmpc2.md 6: a terminating environment needs the episodic model (termination head,
      // gamma (1 - term) targets, planner masking); otherwise the flag would be ignored.
      IWM_CHECK(term[e] == 0.0f || cfg_.episodic, "agent:observe: term[", e + 1,
                "] = 1 (terminated) but the agent was built with episodic = false (got a "
                "terminal transition, expected none; create the agent with episodic = true)");
    }
  }
  // Prior data (expert rollouts) go to their own buffer and count as no env step.
  if (prior && !prior_)
    prior_ = std::make_unique<ReplayBuffer>(cfg_.prior_capacity, cfg_.image_size, cfg_.use_depth,
                                            cfg_.prop_dim, cfg_.action_dim);
  ReplayBuffer& buf = prior ? *prior_ : *buffer_;
  int max_env = n - 1;
  for (int e = 0; envs && e < n; ++e) {
    IWM_CHECK(envs[e] >= 0 && envs[e] < 65536, "agent:observe: env index ", envs[e] + 1,
              " out of range (expected 1..65536)");
    max_env = std::max(max_env, envs[e]);
  }
  if (!prior && static_cast<int>(t0_.size()) <= max_env) t0_.resize(max_env + 1, 1);
  if (cfg_.use_depth) {
    codes_.resize(size_t(n) * S2);
    DepthToCodes(depth, n, codes_.data());
  }
  for (int e = 0; e < n; ++e) {
    const int env = envs ? envs[e] : e;
    buf.Add(env, first[e] != 0, cfg_.use_depth ? codes_.data() + size_t(e) * S2 : nullptr,
            prop + size_t(e) * cfg_.prop_dim, action + size_t(e) * A, reward[e],
            term ? term[e] : 0.0f);
    if (prior) continue;
    if (first[e]) {
      t0_[env] = 1;
      ++episodes_;
    } else {
      ++env_steps_;
    }
  }
  AddPropStats(prop, n);
}

UpdateStats Agent::Update(int n) {
  IWM_CHECK(n >= 0, "agent:update: number of steps must be >= 0 (got ", n, ")");
  ThreadScope ts(Threads());
  UpdateStats mean;
  const int B = cfg_.batch_size, H = cfg_.horizon;
  const bool use_prior = prior_ && cfg_.prior_ratio > 0 && prior_->CanSample(H);
  const bool use_online = buffer_->CanSample(H);
  IWM_CHECK(use_online || use_prior || n == 0,
            "agent:update: the replay buffer holds no "
            "episode with ",
            H + 1, " entries yet (observe more steps first)");
  const int from_prior = !use_prior    ? 0
                         : !use_online ? B
                                       : std::clamp(int(std::lround(cfg_.prior_ratio * B)), 0, B);
  if (sync_stats_ && cfg_.obs_norm && n > 0) SyncPropStats();
  for (int i = 0; i < n; ++i) {
    if (from_prior < B) buffer_->Sample(B, H, rng_update_, &batch_, 0, B - from_prior);
    if (from_prior > 0) prior_->Sample(B, H, rng_update_, &batch_, B - from_prior, from_prior);
    batch_.prior_rows = from_prior;
    NormalizeRows(batch_.prop.data(), (H + 1) * B);
    updater_->DrawNoise(rng_update_, &noise_);
    const UpdateStats s = updater_->Step(batch_, noise_);
    ++updates_;
    using U = UpdateStats;
    const float w = 1.0f / float(n);
    for (float U::*f :
         {&U::consistency_loss, &U::reward_loss, &U::value_loss, &U::termination_loss,
          &U::total_loss, &U::grad_norm, &U::pi_loss, &U::pi_grad_norm, &U::pi_entropy,
          &U::pi_scaled_entropy, &U::q_mean, &U::td_target_mean, &U::bc_loss})
      mean.*f += w * s.*f;
    mean.pi_scale = s.pi_scale;
  }
  return mean;
}

Json Agent::Info() const {
  Json j;
  j["config"] = cfg_.ToJson();
  j["params"] = wm_->NumLearnable();
  int64_t nt = 0;
  for (const auto& p : wm_->target().params()) nt += static_cast<int64_t>(p.size);
  j["params_target"] = nt;
  j["env_steps"] = env_steps_;
  j["updates"] = updates_;
  j["episodes"] = episodes_;
  j["buffer_size"] = buffer_->size();
  j["prior_size"] = prior_ ? prior_->size() : 0;
  j["prior_episodes"] = prior_ ? prior_->num_episodes() : 0;
  j["plan_std"] = planner_->last_std();
  j["planner"] = planner_->name();
  if (cfg_.obs_norm)
    j["obs_stats"] = {{"count", prop_n_}, {"mean", prop_mean_}, {"std", prop_std()}};
  j["buffer_episodes"] = buffer_->num_episodes();
  j["buffer_bytes_per_entry"] =
      ReplayBuffer::BytesPerEntry(cfg_.image_size, cfg_.use_depth, cfg_.prop_dim, cfg_.action_dim);
  j["running_scale"] = updater_->scale().value();
  j["update_flops"] = updater_->Flops();
  j["threads"] = Threads();
  return j;
}

}  // namespace iwm::agent
