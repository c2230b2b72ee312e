// StepTerms: what one control step of an InsertionEnv measures for the reward (no weights:
// Lua composes them, lua/iwm/reward.lua), and the one table that declares them. The env
// fills a StepTerms each step; the pool batches every entry of kStepTerms and kStepFlags
// (BatchTerms, env_pool.h); the binding pushes them under these names as pool:step's terms.
// A new term is a field here and one line in its table.
// Owner: sim engineer. Plain data; units in the descriptions.
#pragma once

#include <array>
#include <cstdint>
#include <iterator>
#include <string>
#include <string_view>
#include <vector>

namespace iwm::sim {

// Termination reasons (EnvPool keeps the last reason per env).
enum class Done : int { kNone = 0, kTimeLimit = 1, kDiverged = 2 };

struct StepTerms {
  double sdf_dist = 0;         // mean distance of plug points to the plug at its goal (m)
  double max_penetration = 0;  // deepest plug point inside the socket (m, >= 0)
  double imitation = 0;        // AutoMate imitation term (0 without demos)
  double keypoint_dist = 0;    // mean keypoint distance to the goal (m)
  double height = 0;           // plug origin above its goal along the socket z (m)
  // Control steps of this episode so far in which the integrator reached CPodes' internal
  // step limit (World::step_limit_hits; the reset's settling steps not counted).
  double step_limit_steps = 0;
  bool success = false;      // AutoMate's test this step
  bool success_any = false;  // ... at any step of this episode
  bool engaged = false;
  Done done = Done::kNone;
  std::string reason;  // why the episode ended ("" while running)
};

// A number per env and step: its Lua name, its field, what it measures.
struct StepTerm {
  const char* name;
  double StepTerms::*field;
  const char* doc;
};
// A flag per env and step (pushed as a boolean).
struct StepFlag {
  const char* name;
  bool (*get)(const StepTerms&);
  const char* doc;
};

inline constexpr StepTerm kStepTerms[] = {
    {"sdf_dist", &StepTerms::sdf_dist, "mean distance of plug points to the plug at its goal (m)"},
    {"max_penetration", &StepTerms::max_penetration, "deepest plug point inside the socket (m)"},
    {"imitation", &StepTerms::imitation, "AutoMate's imitation term (0 without demos)"},
    {"keypoint_dist", &StepTerms::keypoint_dist, "mean keypoint distance to the goal (m)"},
    {"height", &StepTerms::height, "plug origin above its goal along the socket z (m)"},
    {"step_limit_steps", &StepTerms::step_limit_steps,
     "control steps of this episode in which the integrator reached CPodes' internal step "
     "limit (mxstep: a stiff contact)"},
};
inline constexpr StepFlag kStepFlags[] = {
    {"success", [](const StepTerms& t) { return t.success; }, "AutoMate's success test this step"},
    {"success_any", [](const StepTerms& t) { return t.success_any; },
     "the success test passed at some step of this episode"},
    {"engaged", [](const StepTerms& t) { return t.engaged; }, "the plug is engaged in the socket"},
    {"done", [](const StepTerms& t) { return t.done != Done::kNone; },
     "the episode ended this step (the env was reset)"},
    {"time_limit", [](const StepTerms& t) { return t.done == Done::kTimeLimit; },
     "it ended at the time limit"},
    {"diverged", [](const StepTerms& t) { return t.done == Done::kDiverged; },
     "it ended because the simulation diverged"},
};
inline constexpr int kNumStepTerms = static_cast<int>(std::size(kStepTerms));
inline constexpr int kNumStepFlags = static_cast<int>(std::size(kStepFlags));
// The index of a flag in kStepFlags (-1 if absent), at compile time for the hot paths.
constexpr int StepFlagIndex(std::string_view name) {
  for (int k = 0; k < kNumStepFlags; ++k)
    if (std::string_view(kStepFlags[k].name) == name) return k;
  return -1;
}
inline constexpr int kDoneFlag = StepFlagIndex("done");
static_assert(kDoneFlag >= 0, "kStepFlags has no 'done'");

// The terms of n envs, one array per table entry (same order as the tables).
struct BatchTerms {
  std::array<std::vector<double>, kNumStepTerms> values;
  std::array<std::vector<uint8_t>, kNumStepFlags> flags;
  void Resize(int n);
  void Set(int i, const StepTerms& t);
  // By name (a named error for an unknown one).
  const std::vector<double>& value(std::string_view name) const;
  const std::vector<uint8_t>& flag(std::string_view name) const;
};

}  // namespace iwm::sim
