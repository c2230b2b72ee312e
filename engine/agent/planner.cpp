#include "agent/planner.h"

#include <algorithm>

#include "core/error.h"

namespace iwm::agent {

// The registry: one line per planner, its name and the factory its own file defines.
#define IWM_PLANNERS(X)                 \
  X("mppi", NewMppiPlanner)             \
  X("cem", NewCemPlanner)               \
  X("random", NewRandomShootingPlanner) \
  X("policy", NewPolicyPlanner)

#define IWM_DECLARE_PLANNER(name, factory) \
  std::unique_ptr<Planner> factory(WorldModel& wm, const AgentConfig& cfg);
IWM_PLANNERS(IWM_DECLARE_PLANNER)
#undef IWM_DECLARE_PLANNER

namespace {
struct Entry {
  const char* name;
  PlannerFactory make;
};
#define IWM_PLANNER_ENTRY(name, factory) {name, &factory},
const Entry kPlanners[] = {IWM_PLANNERS(IWM_PLANNER_ENTRY)};
#undef IWM_PLANNER_ENTRY
}  // namespace

std::vector<std::string> PlannerNames() {
  std::vector<std::string> names;
  for (const Entry& e : kPlanners) names.emplace_back(e.name);
  std::sort(names.begin(), names.end());
  return names;
}

std::string PlannerNameList() {
  std::string s;
  for (const std::string& n : PlannerNames()) s += (s.empty() ? "" : ", ") + n;
  return s;
}

void CheckLatents(const Mat& z, int latent_dim) {
  IWM_CHECK(z.cols() == latent_dim, "agent.planner:plan: latent has ", z.cols(),
            " columns (expected ", latent_dim, ")");
}

std::unique_ptr<Planner> MakePlanner(const std::string& name, WorldModel& wm,
                                     const AgentConfig& cfg) {
  for (const Entry& e : kPlanners)
    if (name == e.name) return e.make(wm, cfg);
  Fail("iwm.agent: unknown planner '", name, "' (expected one of ", PlannerNameList(), ")");
}

}  // namespace iwm::agent
