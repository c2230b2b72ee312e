// Lua module iwm.sim, demonstrations for the imitation term. Exports:
// (AutoMate's disassembly paths, reversed; given to pool{demos=} or env:set_demos)
//   iwm.sim.generate_demos(assembly, n [, {seed=, scene=, max_attempts=, progress=}])
//                                    -> Demos (AutoMate disassembly paths, reversed)
//   iwm.sim.load_demos(path)         -> Demos
//   demos:save(path)                 writes safetensors (disassembly order)
//   demos:count(), demos:length(), demos:attempts()  paths, steps per path, attempts made
//   demos:path(i)                    path i -> flat T*3
#include <memory>

#include "bind/bind_sim_scene.h"
#include "bind/modules.h"
#include "bind/runtime.h"
#include "core/error.h"
#include "core/rng.h"
#include "sim/demo_generator.h"

namespace iwm::bind {
namespace {

const OptionKeys kGenerateDemosKeys{"iwm.sim.generate_demos",
                                    {"seed", "scene", "max_attempts", "progress"}};

IWM_LUA_FN(l_generate_demos) {
  CheckArgCount(L, 2, 3, "iwm.sim.generate_demos");
  auto a = CheckAssembly(L, 1, "iwm.sim.generate_demos");
  const int64_t n = CheckInteger(L, 2, "iwm.sim.generate_demos", "n");
  IWM_CHECK(n >= 1 && n <= 100000, "iwm.sim.generate_demos: n must be in 1..100000 (got ", n, ")");
  Options o(L, 3, kGenerateDemosKeys, true);
  sim::DemoOptions d;
  d.count = static_cast<int>(n);
  d.seed = static_cast<uint64_t>(o.Integer("seed").value_or(static_cast<int64_t>(GlobalSeed())));
  d.max_attempts = static_cast<int>(o.Integer("max_attempts").value_or(0));
  d.progress = o.Boolean("progress").value_or(true);
  o.PushRaw("scene");
  std::shared_ptr<SceneBox> scene =
      lua_isnil(L, -1) ? DefaultScene(L)
                       : CheckShared<SceneBox>(L, -1, kScene, "iwm.sim.generate_demos");
  lua_pop(L, 1);
  o.Finish();
  std::shared_ptr<const sim::DemoSet> demos = sim::GenerateDemos(scene->cfg, scene->robot, a, d);
  PushShared(L, demos, kDemos);
  return 1;
}

IWM_LUA_FN(l_load_demos) {
  CheckArgCount(L, 1, 1, "iwm.sim.load_demos");
  std::shared_ptr<const sim::DemoSet> d =
      sim::LoadDemos(CheckString(L, 1, "iwm.sim.load_demos", "path"));
  PushShared(L, d, kDemos);
  return 1;
}

IWM_LUA_FN(l_demos_save) {
  const auto& d = CheckShared<const sim::DemoSet>(L, 1, kDemos, "demos:save");
  sim::SaveDemos(*d, CheckString(L, 2, "demos:save", "path"));
  return 0;
}

IWM_LUA_FN(l_demos_count) {
  lua_pushinteger(L, CheckShared<const sim::DemoSet>(L, 1, kDemos, "demos:count")->paths.size());
  return 1;
}

IWM_LUA_FN(l_demos_length) {
  lua_pushinteger(L, CheckShared<const sim::DemoSet>(L, 1, kDemos, "demos:length")->length);
  return 1;
}

IWM_LUA_FN(l_demos_attempts) {
  lua_pushinteger(L, CheckShared<const sim::DemoSet>(L, 1, kDemos, "demos:attempts")->attempts);
  return 1;
}

IWM_LUA_FN(l_demos_path) {
  const auto& d = CheckShared<const sim::DemoSet>(L, 1, kDemos, "demos:path");
  const int64_t i = CheckInteger(L, 2, "demos:path", "index");
  IWM_CHECK(i >= 1 && i <= static_cast<int64_t>(d->paths.size()),
            "demos:path: index out of range (got ", i, ", expected 1..", d->paths.size(), ")");
  const auto& p = d->paths[i - 1];
  PushNumberArray(L, p.data(), static_cast<size_t>(p.size()));
  return 1;
}

}  // namespace

void OpenSimDemos(lua_State* L, int sim_table) {
  static const luaL_Reg demo_methods[] = {
      {"save", l_demos_save},         {"count", l_demos_count}, {"length", l_demos_length},
      {"attempts", l_demos_attempts}, {"path", l_demos_path},   {nullptr, nullptr}};
  RegisterType<const sim::DemoSet>(L, {kDemos, "sim.Demos", demo_methods, nullptr});
  static const luaL_Reg fns[] = {
      {"generate_demos", l_generate_demos}, {"load_demos", l_load_demos}, {nullptr, nullptr}};
  SetFunctions(L, sim_table, fns);
}

}  // namespace iwm::bind
