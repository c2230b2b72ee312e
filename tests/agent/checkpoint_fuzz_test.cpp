// Fuzz-style test of the agent checkpoint's JSON record (issue 18): agent.json of a small
// trained agent fed truncated, bit-flipped and oversized-count variants (tests/fuzz_variants.h),
// with the manifest removed so that only the value checks stand between a bad file and the
// agent (a checkpoint from before manifests). Each must load or throw iwm::Error, never crash
// or throw anything else; the manifest itself is fuzzed too.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <functional>

#include "../fuzz_variants.h"
#include "agent/agent.h"
#include "core/atomic_file.h"
#include "core/json.h"
#include "small_config.h"

namespace iwm::agent {
namespace {

// A saved agent with two finished episodes in its buffer and a few updates.
std::string SavedAgent(const std::string& dir) {
  std::filesystem::remove_all(dir);
  Agent a(TinyAgentConfig(false));
  const int n = 2;
  std::vector<float> prop(n * 4), act(n * 2), rew(n, 0.5f);
  std::vector<uint8_t> first(n, 1), none(n, 0);
  for (int t = 0; t < 12; ++t) {
    for (size_t i = 0; i < prop.size(); ++i) prop[i] = 0.1f * float(t) - 0.05f * float(i);
    if (t > 0) a.Act(nullptr, prop.data(), n, false, act.data());
    a.Observe(nullptr, prop.data(), n, act.data(), rew.data(), nullptr,
              t == 0 || t == 6 ? first.data() : none.data());
  }
  a.Update(2);
  a.Save(dir);
  return ReadFile(dir + "/agent.json");
}

TEST(ReaderFuzz, AgentCheckpointJson) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/agent_checkpoint_fuzz";
  const std::string valid = SavedAgent(dir);
  const std::string manifest = ReadFile(dir + "/manifest.json");
  std::filesystem::remove(dir + "/manifest.json");
  const fuzz::Loader load = [&](const std::string& bytes) {
    WriteFileAtomic(dir + "/agent.json", bytes);
    auto a = Agent::Load(dir);
    std::vector<float> prop(4, 0.1f), act(2);
    a->Act(nullptr, prop.data(), 1, true, act.data());  // a loaded agent must act, finitely
    for (float v : act) EXPECT_TRUE(std::isfinite(v));
  };
  const fuzz::Outcome o = fuzz::Run(load, valid, 200, 12);
  EXPECT_GT(o.errors, 0);
  // Oversized counts and sizes in the record: each a named error before any allocation.
  const Json good = ParseJson(valid, "test", "agent.json");
  auto variant = [&](const std::function<void(Json&)>& edit) {
    Json j = good;
    edit(j);
    return j.dump();
  };
  const std::vector<std::pair<std::function<void(Json&)>, std::string>> edits = {
      {[](Json& j) { j["config"]["buffer_capacity"] = 1e15; }, "buffer_capacity"},
      {[](Json& j) { j["config"]["mlp_dim"] = 1 << 30; }, "mlp_dim"},
      {[](Json& j) { j["config"]["horizon"] = 1e9; }, "horizon"},
      {[](Json& j) { j["planner_envs"] = 1e9; }, "planner_envs"},
      {[](Json& j) { j["buffer"]["size"] = 1e18; }, "buffer.size"},
      {[](Json& j) { j["t0"] = std::vector<int>(100000, 0); }, "t0"},
      {[](Json& j) { j["env_steps"] = 1e300; }, "env_steps"},
      {[](Json& j) { j["running_scale"] = 1e300; }, "running_scale"},
  };
  for (const auto& [edit, key] : edits)
    fuzz::ExpectNamedError(load, variant(edit), key, "oversized " + key);
  // The manifest: flipped or truncated, it is a named error (or, if it still matches, loads).
  WriteFileAtomic(dir + "/agent.json", valid);
  const fuzz::Loader with_manifest = [&](const std::string& bytes) {
    WriteFileAtomic(dir + "/manifest.json", bytes);
    Agent::Load(dir);
  };
  fuzz::Run(with_manifest, manifest, 100, 13);
}

}  // namespace
}  // namespace iwm::agent
