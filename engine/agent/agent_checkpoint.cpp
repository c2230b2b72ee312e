// Agent::Save and Agent::Load (docs/checkpoint-format.md). A save is one commit of the whole
// folder (core/dir_commit.h): the previous checkpoint stays loadable until the new one is
// complete, and its manifest lets a load refuse a torn or corrupt file. Every value read
// back is checked against the configuration before use: counters, ranges, RNG states,
// finiteness of weights, moments and statistics; errors name the file and the key.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <tuple>

#include "agent/agent.h"
#include "core/atomic_file.h"
#include "core/dir_commit.h"
#include "core/error.h"
#include "core/json.h"
#include "core/safetensors.h"
#include "nn/checkpoint.h"

namespace iwm::agent {

namespace {
constexpr int kFormatVersion = 1;
constexpr int64_t kMaxCount = int64_t(1) << 53;  // counters stay exact as JSON numbers
constexpr const char* kLoad = "iwm.agent.load";
// The agent's files; with lua_state.json (train.checkpoint's), a newer save never carries
// old copies of them into its folder.
const std::vector<std::string> kAgentFiles = {"model.safetensors", "train_state.safetensors",
                                              "agent.json", "manifest.json"};

bool PlainName(const std::string& n) {
  return !n.empty() && n[0] != '.' && n.find('/') == std::string::npos &&
         std::find(kAgentFiles.begin(), kAgentFiles.end(), n) == kAgentFiles.end();
}

// A save refuses non-finite values (a diverged update): they would be written, and a later
// load refuses them, so the run's last good checkpoint would be replaced by an unusable one.
void CheckFiniteForSave(const std::vector<nn::NamedTensor>& tensors, const std::string& dir) {
  for (const nn::NamedTensor& t : tensors)
    for (int64_t i = 0, n = NumElements(t.shape); i < n; ++i)
      IWM_CHECK(std::isfinite(t.data[i]), "agent:save: '", t.name, "' element ", i, " is ",
                t.data[i], " (expected finite values; the training diverged, so nothing was ",
                "written to '", dir, "')");
}

// The weights of model.safetensors: model, policy and (with the training state) the target
// Q, a copy of Q that a weights-only load rebuilds.
std::vector<nn::NamedTensor> WeightTensors(WorldModel& wm, bool with_target) {
  std::vector<nn::NamedTensor> out;
  for (ParamStore* st : {&wm.model(), &wm.policy(), &wm.target()}) {
    if (!with_target && st == &wm.target()) continue;
    const auto t = nn::TensorsOf(*st, st->values().data());
    out.insert(out.end(), t.begin(), t.end());
  }
  return out;
}

// The Adam moments of train_state.safetensors, laid out as their stores:
// optim.<model|pi>.exp_avg.<name> and .exp_avg_sq.<name> (non-negative).
std::vector<nn::NamedTensor> MomentTensors(Updater& u, WorldModel& wm) {
  std::vector<nn::NamedTensor> out;
  for (auto [tag, st, adam] : {std::tuple{"model", &wm.model(), &u.model_adam()},
                               std::tuple{"pi", &wm.policy(), &u.pi_adam()}}) {
    const std::string base = std::string("optim.") + tag;
    for (const auto& t : {nn::TensorsOf(*st, adam->m.data(), base + ".exp_avg."),
                          nn::TensorsOf(*st, adam->v.data(), base + ".exp_avg_sq.", true)})
      out.insert(out.end(), t.begin(), t.end());
  }
  return out;
}

Rng RngFrom(const JsonFields& f, const char* key) {
  try {
    return Rng::FromStateString(f.String(key));
  } catch (const Error& e) {
    f.Fail(key, "is not a usable generator state (", e.what(), ")");
  }
}
}  // namespace

Json Agent::PropStatsJson() const {
  Json j = {{"count", prop_n_}, {"mean", prop_mean_}, {"m2", prop_m2_}};
  // A data-parallel copy also keeps its split: the merge of all copies at the last update,
  // and its own entries since (merged at the next update of a resumed run).
  if (sync_stats_) {
    j["synced"] = {{"count", synced_.n}, {"mean", synced_.mean}, {"m2", synced_.m2}};
    j["pending"] = {{"count", pending_.n}, {"mean", pending_.mean}, {"m2", pending_.m2}};
  }
  return j;
}

void Agent::RestorePropStats(const JsonFields& f) {
  if (!f.Has("obs_stats")) return;  // checkpoints from before obs_norm
  const JsonFields o = f.Object("obs_stats");
  auto read = [&](const JsonFields& m, Moments* out) {
    out->n = m.Int("count", 0, kMaxCount);
    out->mean = m.NumberArray("mean", -HUGE_VAL, HUGE_VAL);
    out->m2 = m.NumberArray("m2", 0.0, HUGE_VAL);
    if (int(out->mean.size()) != cfg_.prop_dim || int(out->m2.size()) != cfg_.prop_dim)
      m.Fail("mean", "and m2 must hold prop_dim values each (got ", out->mean.size(), " and ",
             out->m2.size(), ", expected ", cfg_.prop_dim, ")");
  };
  Moments all;
  read(o, &all);
  prop_n_ = all.n;
  prop_mean_ = std::move(all.mean);
  prop_m2_ = std::move(all.m2);
  if (o.Has("synced") != o.Has("pending")) o.Fail("synced", "and pending come together");
  if (o.Has("synced")) {
    read(o.Object("synced"), &synced_);
    read(o.Object("pending"), &pending_);
    if (synced_.n + pending_.n != prop_n_)
      o.Fail("count", "must be synced.count + pending.count (got ", prop_n_, ", expected ",
             synced_.n + pending_.n, ")");
  }
}

void Agent::Save(const std::string& dir, bool training_state,
                 const std::map<std::string, std::string>& files) const {
  for (const auto& kv : files)
    IWM_CHECK(PlainName(kv.first), "agent:save: files: '", kv.first,
              "' cannot be written beside the agent's own files (expected a plain file name "
              "other than "
              "model.safetensors, train_state.safetensors, agent.json and manifest.json)");
  Agent& self = const_cast<Agent&>(*this);
  CheckFiniteForSave(WeightTensors(*self.wm_, training_state), dir);
  if (training_state) CheckFiniteForSave(MomentTensors(*self.updater_, *self.wm_), dir);
  const float scale = self.updater_->scale().value();
  IWM_CHECK(std::isfinite(scale), "agent:save: the running Q scale is ", scale,
            " (expected a finite value; nothing was written to '", dir, "')");
  CommitOptions o;
  o.who = "agent:save";
  o.drop = kAgentFiles;
  o.drop.push_back("lua_state.json");
  CommitDirectory(
      dir,
      [&](const std::string& tmp) {
        WriteCheckpoint(tmp, training_state);
        for (const auto& kv : files) WriteFileAtomic(tmp + "/" + kv.first, kv.second);
      },
      o);
}

void Agent::WriteCheckpoint(const std::string& dir, bool training_state) const {
  Agent& self = const_cast<Agent&>(*this);
  TensorMap weights;
  nn::AddTensors(WeightTensors(*self.wm_, training_state), weights);
  SaveSafetensors(dir + "/model.safetensors", weights,
                  {{"format", "insertionwm.tdmpc2"}, {"version", std::to_string(kFormatVersion)}});
  Json j;
  j["format"] = "insertionwm.tdmpc2";
  j["version"] = kFormatVersion;
  j["config"] = cfg_.ToJson();
  j["env_steps"] = env_steps_;
  j["updates"] = updates_;
  j["episodes"] = episodes_;
  j["running_scale"] = self.updater_->scale().value();
  j["obs_stats"] = PropStatsJson();
  if (!training_state) {
    j["training_state"] = false;
    WriteJsonFile(dir + "/agent.json", j);
    return;
  }
  TensorMap state;
  nn::AddTensors(MomentTensors(*self.updater_, *self.wm_), state);
  // The planner's state (warm-start means; none for a stateless planner).
  std::vector<float>* means = self.planner_->warm_start();
  const int penv = means && !means->empty() ? self.planner_->num_envs() : 0;
  if (penv > 0)
    state["planner.mean"] = {
        DType::kF32, {int64_t(penv), cfg_.horizon, cfg_.action_dim}, means->data()};
  buffer_->AppendTensors(&state);
  if (prior_) prior_->AppendTensors(&state, "prior");
  SaveSafetensors(dir + "/train_state.safetensors", state);
  j["optim_model_step"] = self.updater_->model_adam().step;
  j["optim_pi_step"] = self.updater_->pi_adam().step;
  j["rng_act"] = rng_act_.StateString();
  j["rng_update"] = rng_update_.StateString();
  j["t0"] = t0_;
  j["planner_envs"] = penv;
  j["buffer"] = buffer_->StateJson();
  if (prior_) j["prior_buffer"] = prior_->StateJson();
  WriteJsonFile(dir + "/agent.json", j);
}

std::unique_ptr<Agent> Agent::Load(const std::string& dir) {
  IWM_CHECK(!dir.empty(), kLoad, ": empty folder name (expected a checkpoint folder)");
  RecoverDirectory(dir);  // an interrupted save: its previous checkpoint comes back
  const std::string file = dir + "/agent.json";
  IWM_CHECK(FileExists(file), kLoad, ": '", dir, "' holds no checkpoint (no agent.json)");
  VerifyManifest(dir, kLoad);
  const Json j = ReadJsonFile(file);
  const JsonFields f(j, kLoad, file);
  IWM_CHECK(f.Has("format") && f.At("format") == "insertionwm.tdmpc2", kLoad, ": '", file,
            "' is not an InsertionWM agent checkpoint (expected format insertionwm.tdmpc2)");
  const int64_t version = f.Int("version", 0, INT32_MAX);
  IWM_CHECK(version == kFormatVersion, kLoad, ": checkpoint version ", version, " (expected ",
            kFormatVersion, ")");
  AgentConfig cfg;
  try {
    cfg = AgentConfig::FromJson(f.At("config"));
  } catch (const Error& e) {
    f.Fail("config", "is not a valid configuration (", e.what(), ")");
  }
  auto agent = std::make_unique<Agent>(cfg);
  Agent& a = *agent;
  const bool training = f.Has("training_state") ? f.Bool("training_state") : true;
  nn::LoadTensors(*SafetensorsFile::Open(dir + "/model.safetensors"),
                  WeightTensors(*a.wm_, training), "", false, kLoad);
  a.RestorePropStats(f);
  a.updater_->scale().set_value(float(f.Number("running_scale", 1e-30, 1e30)));
  a.env_steps_ = f.Int("env_steps", 0, kMaxCount);
  a.updates_ = f.Int("updates", 0, kMaxCount);
  a.episodes_ = f.Int("episodes", 0, kMaxCount);
  if (!training) {
    // Weights only: the target Q starts as a copy of Q (as at initialisation), the
    // optimisers from zero moments, the buffers empty; the counters say what was trained.
    ParamStore& m = a.wm_->model();
    std::copy(m.values().begin() + a.wm_->q_offset(), m.values().end(),
              a.wm_->target().values().begin());
    return agent;
  }
  a.RestoreTrainState(dir + "/train_state.safetensors", f);
  return agent;
}

void Agent::RestoreTrainState(const std::string& path, const JsonFields& f) {
  auto s = SafetensorsFile::Open(path);
  nn::LoadTensors(*s, MomentTensors(*updater_, *wm_), "", false, kLoad);
  updater_->model_adam().step = f.Int("optim_model_step", 0, kMaxCount);
  updater_->pi_adam().step = f.Int("optim_pi_step", 0, kMaxCount);
  const int penv = int(f.Int("planner_envs", 0, 65536));
  if (penv > 0) {
    planner_->Resize(penv);
    std::vector<float>* means = planner_->warm_start();
    if (!means)
      f.Fail("planner_envs", "is ", penv, " but planner '", cfg_.planner,
             "' keeps no warm start (expected 0)");
    nn::LoadTensors(*s, {{"planner.mean", {penv, cfg_.horizon, cfg_.action_dim}, means->data()}},
                    "", false, kLoad);
  }
  buffer_->Restore(*s, f.Object("buffer"));
  if (f.Has("prior_buffer")) {
    prior_ = std::make_unique<ReplayBuffer>(cfg_.prior_capacity, cfg_.image_size, cfg_.use_depth,
                                            cfg_.prop_dim, cfg_.action_dim);
    prior_->Restore(*s, f.Object("prior_buffer"), "prior");
  }
  rng_act_ = RngFrom(f, "rng_act");
  rng_update_ = RngFrom(f, "rng_update");
  const std::vector<int64_t> t0 = f.IntArray("t0", 0, 1);
  if (t0.size() > 65536) f.Fail("t0", "lists more than 65536 envs (got ", t0.size(), ")");
  t0_.assign(t0.begin(), t0.end());
}

}  // namespace iwm::agent
