// Agent: replay buffer (FIFO, windows inside episodes, determinism), planner behaviour and
// allocation-free steady state, config strictness, and resume continuity (a loaded
// checkpoint continues bit-for-bit like the uninterrupted run).
#include "agent/agent.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <new>

#include "agent/point_mass_env.h"
#include "core/atomic_file.h"
#include "core/dir_commit.h"
#include "core/error.h"
#include "core/json.h"
#include "core/safetensors.h"
#include "small_config.h"

using namespace iwm;
using namespace iwm::agent;

// Replacing operator new with malloc and delete with free is the point here; GCC 12 warns
// about the pairing when it inlines them.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
// Counts heap allocations made by this thread while armed.
static std::atomic<int64_t> g_allocs{0};
static thread_local bool g_armed = false;
void* operator new(size_t n) {
  if (g_armed) ++g_allocs;
  void* p = std::malloc(n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
// The nothrow form too (std::stable_sort's buffer): AddressSanitizer has its own, and its
// memory freed by the free() below is an alloc-dealloc mismatch there.
void* operator new(size_t n, const std::nothrow_t&) noexcept {
  if (g_armed) ++g_allocs;
  return std::malloc(n ? n : 1);
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }

namespace {

AgentConfig Tiny(bool depth = true) { return TinyAgentConfig(depth); }

struct Runner {
  PointMassEnv env;
  explicit Runner(int img)
      : env([&] {
          PointMassConfig e;
          e.num_envs = 3;
          e.image_size = img;
          e.episode_steps = 10;
          return e;
        }()) {}
  // One vector step: act, step, observe (+ first entries of reset envs); returns actions.
  std::vector<float> Step(Agent& a, const std::vector<float>* forced = nullptr) {
    const int n = env.num_envs(), S2 = env.cfg().image_size * env.cfg().image_size;
    std::vector<float> act(n * 2);
    if (forced)
      act = *forced;
    else
      a.Act(env.depth().data(), env.prop().data(), n, false, act.data());
    env.Step(act.data());
    std::vector<float> d = env.depth(), p = env.prop();
    for (int e = 0; e < n; ++e)
      if (env.done()[e]) {
        std::copy_n(env.final_depth().data() + size_t(e) * S2, S2, d.data() + size_t(e) * S2);
        std::copy_n(env.final_prop().data() + e * 4, 4, p.data() + e * 4);
      }
    std::vector<uint8_t> zeros(n, 0), ones(1, 1);
    if (!forced)
      a.Observe(d.data(), p.data(), n, act.data(), env.reward().data(), nullptr, zeros.data());
    for (int e = 0; e < n; ++e)
      if (env.done()[e] && !forced)
        a.Observe(env.depth().data() + size_t(e) * S2, env.prop().data() + e * 4, 1, act.data(),
                  env.reward().data(), nullptr, ones.data(), &e);
    return act;
  }
  void Begin(Agent& a) {
    std::vector<uint8_t> ones(env.num_envs(), 1);
    std::vector<float> z(env.num_envs() * 2, 0.0f);
    a.Observe(env.depth().data(), env.prop().data(), env.num_envs(), z.data(), z.data(), nullptr,
              ones.data());
  }
};

}  // namespace

TEST(AgentBuffer, FifoWindowsStayInsideEpisodes) {
  ReplayBuffer buf(50, 8, false, 1, 1);
  // Two envs interleaved; prop holds (episode id * 100 + t), action holds the env.
  for (int t = 0; t < 40; ++t)
    for (int e = 0; e < 2; ++e) {
      const int ep = t / 8;
      const float prop = float(ep * 100 + (t % 8) + e * 1000);
      const float act = float(e);
      buf.Add(e, t % 8 == 0, nullptr, &prop, &act, float(t), 0.0f);
    }
  EXPECT_EQ(buf.size(), 50);
  EXPECT_EQ(buf.total_added(), 80);
  Rng rng(3);
  UpdateBatch b;
  buf.Sample(64, 3, rng, &b);
  for (int i = 0; i < 64; ++i) {
    const float p0 = b.prop[i];
    for (int t = 1; t <= 3; ++t) {
      EXPECT_EQ(b.prop[size_t(t) * 64 + i], p0 + t) << "window crosses an episode";
      EXPECT_EQ(b.action[size_t(t - 1) * 64 + i], p0 >= 1000 ? 1.0f : 0.0f);
      EXPECT_FALSE(std::isnan(b.reward[size_t(t - 1) * 64 + i]));
    }
    // The oldest 30 entries (t < 15) were evicted.
    EXPECT_GE(std::fmod(p0, 1000.0f), 100.0f * 1) << "sampled an evicted entry";
  }
  Rng r1(9), r2(9);
  UpdateBatch b1, b2;
  buf.Sample(16, 3, r1, &b1);
  buf.Sample(16, 3, r2, &b2);
  EXPECT_EQ(b1.prop, b2.prop);
  EXPECT_EQ(ReplayBuffer::BytesPerEntry(96, true, 24, 6), 18573u);
  EXPECT_LT(ReplayBuffer::BytesPerEntry(96, true, 24, 6) * 1000000.0, 20e9);
}

TEST(AgentConfigTest, StrictKeysAndPresets) {
  Json j = {{"preset", "1M"}, {"action_dim", 3}};
  AgentConfig c = AgentConfig::FromJson(j);
  EXPECT_EQ(c.latent_dim, 128);
  EXPECT_EQ(c.mlp_dim, 384);
  EXPECT_EQ(c.num_q, 2);
  EXPECT_EQ(c.action_dim, 3);
  EXPECT_THROW(AgentConfig::FromJson({{"laten_dim", 3}}), iwm::Error);
  EXPECT_THROW(AgentConfig::FromJson({{"preset", "7M"}}), iwm::Error);
  EXPECT_THROW(AgentConfig::FromJson({{"num_elites", 9999}}), iwm::Error);
  EXPECT_THROW(AgentConfig::FromJson({{"latent_dim", "big"}}), iwm::Error);
  const AgentConfig back = AgentConfig::FromJson(c.ToJson());
  EXPECT_EQ(back.ToJson(), c.ToJson());
}

TEST(AgentPlanner, ActionsInRangeDeterministicAndAllocationFree) {
  AgentConfig c = Tiny();
  c.seed_steps = 0;
  Agent a(c), b(c);
  Runner r(c.image_size);
  const int n = 3;
  std::vector<float> act(n * 2), act2(n * 2);
  a.Act(r.env.depth().data(), r.env.prop().data(), n, false, act.data());
  b.Act(r.env.depth().data(), r.env.prop().data(), n, false, act2.data());
  EXPECT_EQ(act, act2);
  for (float x : act) EXPECT_LE(std::fabs(x), 1.0f);
  // Steady state: a second call with the same N performs no heap allocation.
  Mat z;
  a.Encode(r.env.depth().data(), r.env.prop().data(), n, &z);
  std::vector<uint8_t> t0(n, 0);
  a.planner().Plan(z, t0.data(), true, a.act_rng(), act.data());
  g_allocs = 0;
  g_armed = true;
  a.planner().Plan(z, t0.data(), true, a.act_rng(), act.data());
  g_armed = false;
  EXPECT_EQ(g_allocs.load(), 0) << "planner allocated in steady state";
  // So do the other registered planners, training and evaluation calls alike.
  for (const std::string& name : PlannerNames()) {
    AgentConfig pc = c;
    pc.planner = name;
    Agent p(pc);
    for (int eval = 0; eval < 2; ++eval) {
      p.planner().Plan(z, t0.data(), eval, p.act_rng(), act.data());
      g_allocs = 0;
      g_armed = true;
      p.planner().Plan(z, t0.data(), eval, p.act_rng(), act.data());
      g_armed = false;
      EXPECT_EQ(g_allocs.load(), 0) << name << " allocated in steady state";
      for (float x : act) EXPECT_LE(std::fabs(x), 1.0f) << name;
    }
  }
  // Bad input: a NaN proprio value is a named error.
  std::vector<float> bad = r.env.prop();
  bad[1] = NAN;
  try {
    a.Act(r.env.depth().data(), bad.data(), n, false, act.data());
    FAIL() << "expected an error";
  } catch (const iwm::Error& e) {
    EXPECT_NE(std::string(e.what()).find("agent:act: prop[1][2] is not finite"), std::string::npos)
        << e.what();
  }
}

TEST(AgentCheckpoint, ResumeContinuesBitForBit) {
  const AgentConfig c = Tiny();
  const std::string dir = std::string(IWM_TEST_TMP) + "/agent_resume";
  std::filesystem::remove_all(dir);
  std::vector<std::vector<float>> history;  // actions of the first run before the save
  std::vector<std::vector<float>> actions_a, actions_b;
  std::vector<float> loss_a, loss_b;
  {
    Agent a(c);
    Runner r(c.image_size);
    r.Begin(a);
    for (int s = 0; s < 20; ++s) history.push_back(r.Step(a));
    a.Update(5);
    a.Save(dir);
    for (int s = 0; s < 6; ++s) {
      actions_a.push_back(r.Step(a));
      loss_a.push_back(a.Update(2).total_loss);
    }
  }
  {
    auto b = Agent::Load(dir);
    EXPECT_EQ(b->env_steps(), 60);
    EXPECT_EQ(b->updates(), 5);
    Runner r(c.image_size);
    for (const auto& h : history) r.Step(*b, &h);  // replay the env to the saved state
    for (int s = 0; s < 6; ++s) {
      actions_b.push_back(r.Step(*b));
      loss_b.push_back(b->Update(2).total_loss);
    }
  }
  for (size_t i = 0; i < actions_a.size(); ++i)
    for (size_t j = 0; j < actions_a[i].size(); ++j)
      if (actions_a[i][j] != actions_b[i][j])
        std::printf("diff step %zu [%zu]: %.9g vs %.9g\n", i, j, actions_a[i][j], actions_b[i][j]);
  EXPECT_EQ(actions_a, actions_b);
  EXPECT_EQ(loss_a, loss_b);
  // A corrupt checkpoint is a named error, not a crash.
  {
    std::string bytes = ReadFile(dir + "/model.safetensors");
    bytes.resize(bytes.size() / 2);
    WriteFileAtomic(dir + "/model.safetensors", bytes);
    EXPECT_THROW(Agent::Load(dir), iwm::Error);
    EXPECT_THROW(Agent::Load(dir + "/missing"), iwm::Error);
  }
}

// Episodic termination (tdmpc2.md 6): a terminal flag without episodic = true is a named
// error; with it, the termination head exists, is trained (BCE reported), is saved under
// "termination.*" and a loaded agent continues bit-for-bit.
TEST(AgentEpisodic, TerminationHeadTrainedSavedAndRequired) {
  AgentConfig c = Tiny();
  {
    Agent a(c);
    Runner r(c.image_size);
    r.Begin(a);
    const int n = r.env.num_envs();
    std::vector<float> d = r.env.depth(), p = r.env.prop(), act(n * 2, 0.1f), rew(n, 0.0f);
    std::vector<float> term(n, 0.0f);
    std::vector<uint8_t> zeros(n, 0);
    term[1] = 1.0f;
    try {
      a.Observe(d.data(), p.data(), n, act.data(), rew.data(), term.data(), zeros.data());
      ADD_FAILURE() << "a terminal transition was accepted without episodic = true";
    } catch (const iwm::Error& e) {
      EXPECT_NE(std::string(e.what()).find("episodic = false"), std::string::npos) << e.what();
    }
    EXPECT_EQ(a.model().model().Find("termination.0.weight"), -1);
  }
  c.episodic = true;
  const std::string dir = std::string(IWM_TEST_TMP) + "/agent_episodic";
  std::filesystem::remove_all(dir);
  std::vector<float> loss_a, loss_b, term_a;
  std::vector<std::vector<float>> history, acts_a, acts_b;
  // Episodes end in a termination on the last step, as a terminating task would.
  auto step = [&](Agent& a, Runner& r, const std::vector<float>* forced) {
    const int n = r.env.num_envs(), S2 = c.image_size * c.image_size;
    std::vector<float> act(n * 2);
    if (forced)
      act = *forced;
    else
      a.Act(r.env.depth().data(), r.env.prop().data(), n, false, act.data());
    r.env.Step(act.data());
    std::vector<float> d = r.env.depth(), p = r.env.prop(), term(n, 0.0f);
    for (int e = 0; e < n; ++e)
      if (r.env.done()[e]) {
        std::copy_n(r.env.final_depth().data() + size_t(e) * S2, S2, d.data() + size_t(e) * S2);
        std::copy_n(r.env.final_prop().data() + e * 4, 4, p.data() + e * 4);
        term[e] = 1.0f;
      }
    std::vector<uint8_t> zeros(n, 0), ones(1, 1);
    if (!forced) {
      a.Observe(d.data(), p.data(), n, act.data(), r.env.reward().data(), term.data(),
                zeros.data());
      for (int e = 0; e < n; ++e)
        if (r.env.done()[e])
          a.Observe(r.env.depth().data() + size_t(e) * S2, r.env.prop().data() + e * 4, 1,
                    act.data(), r.env.reward().data(), nullptr, ones.data(), &e);
    }
    return act;
  };
  {
    Agent a(c);
    EXPECT_GE(a.model().model().Find("termination.2.weight"), 0);
    Runner r(c.image_size);
    r.Begin(a);
    for (int s = 0; s < 20; ++s) history.push_back(step(a, r, nullptr));
    const UpdateStats first = a.Update(1);
    EXPECT_GT(first.termination_loss, 0.0f);
    UpdateStats last;
    for (int i = 0; i < 30; ++i) last = a.Update(1);
    EXPECT_LT(last.termination_loss, first.termination_loss);  // the head learns the flags
    a.Save(dir);
    for (int s = 0; s < 4; ++s) {
      acts_a.push_back(step(a, r, nullptr));
      loss_a.push_back(a.Update(1).termination_loss);
    }
  }
  {
    auto b = Agent::Load(dir);
    EXPECT_TRUE(b->cfg().episodic);
    Runner r(c.image_size);
    for (const auto& h : history) step(*b, r, &h);
    for (int s = 0; s < 4; ++s) {
      acts_b.push_back(step(*b, r, nullptr));
      loss_b.push_back(b->Update(1).termination_loss);
    }
  }
  EXPECT_EQ(acts_a, acts_b);
  EXPECT_EQ(loss_a, loss_b);
  auto f = iwm::SafetensorsFile::Open(dir + "/model.safetensors");
  EXPECT_NO_THROW(f->Get("termination.0.ln.weight"));
  auto s = iwm::SafetensorsFile::Open(dir + "/train_state.safetensors");
  EXPECT_NO_THROW(s->Get("optim.model.exp_avg.termination.2.weight"));
}

namespace {
// An agent that has acted, observed and updated; Snapshot is what a checkpoint must hold
// together: the counters and the weights of one save.
struct Trained {
  Agent a{Tiny()};
  Runner r{Tiny().image_size};
  Trained() {
    r.Begin(a);
    Advance(20);
  }
  void Advance(int steps) {
    for (int s = 0; s < steps; ++s) r.Step(a);
    a.Update(2);
  }
};
struct Snapshot {
  int64_t env_steps, updates;
  nn::FloatBuf weights;
  explicit Snapshot(Agent& a)
      : env_steps(a.env_steps()), updates(a.updates()), weights(a.model().model().values()) {}
  bool operator==(const Snapshot& o) const {
    return env_steps == o.env_steps && updates == o.updates && weights == o.weights;
  }
};
}  // namespace

// Issue 18.1: a save that fails part way (a kill, a full disk) used to leave the folder
// replaced file by file: weights of the new save with counters and optimiser of the old.
TEST(AgentCheckpoint, FailedSaveKeepsThePreviousCheckpointWhole) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/agent_failed_save";
  std::filesystem::remove_all(dir);
  Trained t;
  t.a.Save(dir);
  const Snapshot saved(t.a);
  t.Advance(10);
  ASSERT_FALSE(Snapshot(t.a) == saved);
  // The write fails once model.safetensors is complete, inside train_state.safetensors.
  SetAtomicWriteFailAfterForTest(int64_t(std::filesystem::file_size(dir + "/model.safetensors")) +
                                 64);
  EXPECT_THROW(t.a.Save(dir), iwm::Error);
  SetAtomicWriteFailAfterForTest(-1);
  auto b = Agent::Load(dir);
  EXPECT_TRUE(Snapshot(*b) == saved)
      << "loaded a mix: env_steps " << b->env_steps() << " (saved " << saved.env_steps << ")";
}

// A crash at each step of the folder's commit: the load gets one save whole, old or new.
TEST(AgentCheckpoint, CrashAtEveryCommitStepLoadsOneSaveWhole) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/agent_crash_commit";
  std::filesystem::remove_all(dir);
  Trained t;
  for (int step = 1; step <= 4; ++step) {
    t.a.Save(dir);
    const Snapshot before(t.a);
    t.Advance(4);
    const Snapshot after(t.a);
    SetCommitCrashForTest(step);
    EXPECT_THROW(t.a.Save(dir, true, {{"lua_state.json", "{}"}}), iwm::Error);
    SetCommitCrashForTest(0);
    auto b = Agent::Load(dir);
    const Snapshot got(*b);
    EXPECT_TRUE(got == before || got == after) << "step " << step;
    EXPECT_EQ(FileExists(dir + "/lua_state.json"), got == after);
  }
}

// Issue 18.4: values read from agent.json are checked before use (a head of 1e9 crashed,
// -1 corrupted the heap, an all-zero RNG looped forever, a negative Adam step gave NaN);
// errors name the file and the key.
TEST(AgentCheckpoint, CorruptValuesAreNamedErrors) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/agent_corrupt_values";
  std::filesystem::remove_all(dir);
  Trained t;
  t.a.Save(dir);
  // Without the manifest (as a checkpoint from before manifests), only the checks of the
  // values stand between a bad file and the agent.
  std::filesystem::remove(dir + "/manifest.json");
  const std::string file = dir + "/agent.json";
  const Json good = ReadJsonFile(file);
  auto expect = [&](const std::function<void(Json&)>& edit, const std::string& want) {
    Json j = good;
    edit(j);
    WriteJsonFile(file, j);
    try {
      Agent::Load(dir);
      ADD_FAILURE() << "loaded; expected an error with: " << want;
    } catch (const iwm::Error& e) {
      EXPECT_NE(std::string(e.what()).find(want), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).rfind("iwm.agent.load: ", 0), 0u) << e.what();
    }
  };
  const std::string in = "'" + file + "' key '";
  expect([](Json& j) { j["buffer"]["head"] = 1e9; }, in + "buffer.head' out of range");
  expect([](Json& j) { j["buffer"]["head"] = -1; }, in + "buffer.head' out of range");
  expect([](Json& j) { j["buffer"]["size"] = 501; }, in + "buffer.size' out of range");
  expect([](Json& j) { j["buffer"]["episodes"][0]["slots"][0] = 99999; },
         in + "buffer.episodes[1].slots[1]' out of range");
  expect([](Json& j) { j["buffer"]["episodes"][1]["slots"] = j["buffer"]["episodes"][0]["slots"]; },
         in + "buffer.episodes[2].slots' lists slot");
  expect([](Json& j) { j["rng_act"] = "1:2:0:0:0:0:0:0"; },
         in + "rng_act' is not a usable generator state (Rng state: the four xoshiro words are all "
              "zero");
  expect([](Json& j) { j["optim_model_step"] = -1; }, in + "optim_model_step' out of range");
  expect([](Json& j) { j["env_steps"] = 1e300; }, in + "env_steps' must be an integer");
  expect([](Json& j) { j["env_steps"] = -5; }, in + "env_steps' out of range");
  expect([](Json& j) { j["env_steps"] = 1.5; }, in + "env_steps' must be an integer");
  expect([](Json& j) { j["updates"] = "many"; }, in + "updates' must be an integer (got \"many\")");
  expect([](Json& j) { j["running_scale"] = nullptr; }, in + "running_scale' must be a number");
  expect([](Json& j) { j.erase("episodes"); }, in + "episodes' is missing");
  expect([](Json& j) { j["t0"] = {2, 0, 0}; }, in + "t0[1]' out of range");
  expect([](Json& j) { j["obs_stats"]["m2"][0] = -1.0; },
         in + "obs_stats.m2' entry 1 out of range");
  expect([](Json& j) { j["config"]["latent_dim"] = -8; },
         in + "config' is not a valid configuration (iwm.agent: option latent_dim");
  expect([](Json& j) { j["version"] = "1"; }, in + "version' must be an integer");
  WriteJsonFile(file, good);
  // NaN weights and negative second moments are refused too, naming the tensor.
  auto poison = [&](const std::string& name, const std::string& tensor, float v) {
    auto f = SafetensorsFile::Open(dir + "/" + name);
    std::map<std::string, std::string> bytes;
    TensorMap map;
    for (const auto& [k, view] : f->tensors()) {
      bytes[k].assign(static_cast<const char*>(view.data), view.nbytes());
      if (k == tensor) std::memcpy(bytes[k].data(), &v, sizeof v);
      map[k] = {view.dtype, view.shape, bytes[k].data()};
    }
    const Metadata meta = f->metadata();
    f.reset();
    SaveSafetensors(dir + "/" + name, map, meta);
  };
  const std::string w = t.a.model().model().params().front().name;
  auto expect_tensor = [&](const std::string& name, const std::string& tensor, float v,
                           const std::string& want) {
    const std::string keep = ReadFile(dir + "/" + name);
    poison(name, tensor, v);
    try {
      Agent::Load(dir);
      ADD_FAILURE() << "loaded " << tensor << " = " << v;
    } catch (const iwm::Error& e) {
      EXPECT_NE(std::string(e.what()).find("tensor '" + tensor + "' element 0 is " + want),
                std::string::npos)
          << e.what();
    }
    WriteFileAtomic(dir + "/" + name, keep);
  };
  expect_tensor("model.safetensors", w, NAN, "nan");
  expect_tensor("model.safetensors", w, INFINITY, "inf");
  expect_tensor("train_state.safetensors", "optim.model.exp_avg_sq." + w, -1.0f, "-1");
  expect_tensor("train_state.safetensors",
                "optim.pi.exp_avg." + t.a.model().policy().params().front().name, NAN, "nan");
  EXPECT_NO_THROW(Agent::Load(dir));
}

// Issue 18.4: a diverged update (NaN weights) was saved, replacing the last good checkpoint
// with one that no load accepts. Saves refuse non-finite values and leave the folder as it
// was.
TEST(AgentCheckpoint, SaveRefusesNonFiniteValues) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/agent_save_nonfinite";
  std::filesystem::remove_all(dir);
  Trained t;
  t.a.Save(dir);
  const Snapshot saved(t.a);
  const std::string good = ReadFile(dir + "/model.safetensors");
  auto expect = [&](float* slot, float bad, const std::string& want, bool training_state) {
    const float keep = *slot;
    *slot = bad;
    try {
      t.a.Save(dir, training_state);
      ADD_FAILURE() << "saved " << bad << "; expected an error with: " << want;
    } catch (const iwm::Error& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind("agent:save: ", 0), 0u) << m;
      EXPECT_NE(m.find(want), std::string::npos) << m;
      EXPECT_NE(m.find("nothing was written to '" + dir + "'"), std::string::npos) << m;
    }
    *slot = keep;
    EXPECT_EQ(ReadFile(dir + "/model.safetensors"), good) << "the folder is untouched";
  };
  ParamStore& m = t.a.model().model();
  const nn::ParamInfo& last = m.params().back();
  expect(m.values().data() + last.offset + 3, NAN, "'" + last.name + "' element 3 is nan", true);
  expect(m.values().data(), INFINITY, "'" + m.params().front().name + "' element 0 is inf", false);
  ParamStore& pi = t.a.model().policy();
  expect(pi.values().data(), -INFINITY, "'" + pi.params().front().name + "' element 0 is -inf",
         false);
  ParamStore& tq = t.a.model().target();
  expect(tq.values().data(), NAN, "'" + tq.params().front().name + "' element 0 is nan", true);
  expect(t.a.updater().model_adam().v.data(), NAN,
         "'optim.model.exp_avg_sq." + m.params().front().name + "' element 0 is nan", true);
  t.a.Save(dir);  // finite again: saves
  EXPECT_TRUE(Snapshot(*Agent::Load(dir)) == saved);
}
