// Lua module iwm.nn, part 2: layers (Modules) and Adam. Exports:
//   iwm.nn.linear{input=, output=, init=, bias=, seed=}   Linear layer (init normal|zero|torch)
//   iwm.nn.mlp{input=, hidden=, output=, act=, dropout=, zero_init=, seed=}  TD-MPC2 mlp
//   iwm.nn.ensemble{members=, input=, hidden=, output=, act=, dropout=, zero_init=, seed=}
//   iwm.nn.conv2d{in_channels=, out_channels=, kernel=, stride=, act=, seed=}
//   m:forward(v [, {train=, frozen=}]) -> Var on v's tape (train: dropout on, seeded); and
//                                    m(t): inference on a Tensor -> Tensor (no gradients)
//   m:parameters()                   {name = Tensor copy} in PyTorch names and layout
//   m:num_parameters()               count of learnable numbers
//   m:save(path)                     safetensors checkpoint
//   m:load(path [, {prefix=}])       strict load, every mismatch named; prefix: the module is
//                                    the file's tensors prefix + name (one head of a bigger file)
//   iwm.nn.adam{params=, lr=, beta1=, beta2=, eps=, clip=}  Adam over a module or a list of
//                                    modules; clip = global grad-norm limit (default none)
//   opt:step() -> grad norm          clip (if set), update, and zero the gradients
//   opt:zero_grad(), opt:set_lr(lr), opt:lr(), opt:steps()  zero the gradients; set or read
//                                    the learning rate; the number of steps taken
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "bind/bind_nn_internal.h"
#include "bind/runtime.h"
#include "core/error.h"
#include "core/rng.h"
#include "nn/nn.h"

namespace iwm::bind::nn_bind {
namespace {

using nn::Tensor;
using nn::Var;

struct LModule {
  std::unique_ptr<nn::Module> module;
  std::string kind;
  Rng rng;         // dropout masks in training mode
  nn::Tape infer;  // inference tape for m(t)
};

struct LAdam {
  nn::Adam adam;
  nn::ParameterSet params;
  std::vector<std::shared_ptr<LModule>> modules;  // keeps parameters alive
  float clip = 0;
};

// ---- modules ----
uint64_t SeedOf(Options& o) {
  auto s = o.Integer("seed");
  IWM_CHECK(!s || *s >= 0, "iwm.nn: option 'seed' must be >= 0 (got ", s.value_or(0), ")");
  return s ? static_cast<uint64_t>(*s) : GlobalSeed();
}

void PushModule(lua_State* L, std::unique_ptr<nn::Module> m, const std::string& kind,
                uint64_t seed) {
  auto box = std::make_shared<LModule>();
  box->module = std::move(m);
  box->kind = kind;
  box->rng = Rng(seed, 0xd80f);
  PushShared(L, box, kModule);
}

int64_t Positive(Options& o, const char* key, const char* fn) {
  const int64_t v = *o.Integer(key, true);
  IWM_CHECK(v >= 1, fn, ": option '", key, "' must be >= 1 (got ", v, ")");
  return v;
}

const OptionKeys kLinearKeys{"iwm.nn.linear", {"input", "output", "init", "bias", "seed"}};
IWM_LUA_FN(l_linear) {
  const char* fn = "iwm.nn.linear";
  CheckArgCount(L, 1, 1, fn);
  Options o(L, 1, fn, kLinearKeys);
  const int64_t in = Positive(o, "input", fn), out = Positive(o, "output", fn);
  const std::string init = o.String("init").value_or("normal");
  const bool bias = o.Boolean("bias").value_or(true);
  const uint64_t seed = SeedOf(o);
  o.Finish();
  nn::LinearInit li = nn::LinearInit::kNormal002;
  if (init == "zero")
    li = nn::LinearInit::kZero;
  else if (init == "torch")
    li = nn::LinearInit::kTorchDefault;
  else
    IWM_CHECK(init == "normal", fn, ": option 'init' is '", init,
              "' (expected normal, zero or torch)");
  Rng rng(seed);
  PushModule(L, std::make_unique<nn::Linear>(in, out, rng, li, bias), "Linear", seed);
  return 1;
}

nn::MlpConfig ReadMlp(Options& o, const char* fn) {
  nn::MlpConfig c;
  c.in = Positive(o, "input", fn);
  c.out = Positive(o, "output", fn);
  for (double h : o.NumberArray("hidden").value_or(std::vector<double>{})) {
    IWM_CHECK(h >= 1 && h == std::floor(h), fn, ": option 'hidden' holds ", h,
              " (expected positive integers)");
    c.hidden.push_back(static_cast<int64_t>(h));
  }
  c.out_act = nn::ActFromName(o.String("act").value_or("none"));
  c.dropout = static_cast<float>(o.Number("dropout").value_or(0.0));
  c.zero_init_output = o.Boolean("zero_init").value_or(false);
  return c;
}

const OptionKeys kMlpKeys{"iwm.nn.mlp",
                          {"input", "hidden", "output", "act", "dropout", "zero_init", "seed"}};
IWM_LUA_FN(l_mlp) {
  const char* fn = "iwm.nn.mlp";
  CheckArgCount(L, 1, 1, fn);
  Options o(L, 1, fn, kMlpKeys);
  nn::MlpConfig c = ReadMlp(o, fn);
  const uint64_t seed = SeedOf(o);
  o.Finish();
  Rng rng(seed);
  PushModule(L, std::make_unique<nn::Mlp>(c, rng), "Mlp", seed);
  return 1;
}

const OptionKeys kEnsembleKeys{
    "iwm.nn.ensemble",
    {"members", "input", "hidden", "output", "act", "dropout", "zero_init", "seed"}};
IWM_LUA_FN(l_ensemble) {
  const char* fn = "iwm.nn.ensemble";
  CheckArgCount(L, 1, 1, fn);
  Options o(L, 1, fn, kEnsembleKeys);
  const int64_t k = Positive(o, "members", fn);
  nn::MlpConfig c = ReadMlp(o, fn);
  const uint64_t seed = SeedOf(o);
  o.Finish();
  Rng rng(seed);
  PushModule(L, std::make_unique<nn::Ensemble>(static_cast<int>(k), c, rng), "Ensemble", seed);
  return 1;
}

const OptionKeys kConv2dKeys{"iwm.nn.conv2d",
                             {"in_channels", "out_channels", "kernel", "stride", "act", "seed"}};
IWM_LUA_FN(l_conv2d) {
  const char* fn = "iwm.nn.conv2d";
  CheckArgCount(L, 1, 1, fn);
  Options o(L, 1, fn, kConv2dKeys);
  const int64_t ci = Positive(o, "in_channels", fn), co = Positive(o, "out_channels", fn);
  const int64_t k = Positive(o, "kernel", fn);
  const int64_t s = o.Integer("stride").value_or(1);
  const nn::Act act = nn::ActFromName(o.String("act").value_or("none"));
  const uint64_t seed = SeedOf(o);
  o.Finish();
  Rng rng(seed);
  PushModule(L,
             std::make_unique<nn::Conv2d>(static_cast<int>(ci), static_cast<int>(co),
                                          static_cast<int>(k), static_cast<int>(s), rng, act),
             "Conv2d", seed);
  return 1;
}

const std::shared_ptr<LModule>& CheckModule(lua_State* L, int idx, const char* fn) {
  return CheckShared<LModule>(L, idx, kModule, fn);
}

const OptionKeys kForwardKeys{"m:forward", {"train", "frozen"}};
IWM_LUA_FN(l_module_forward) {
  const char* fn = "Module:forward";
  CheckArgCount(L, 2, 3, fn);
  auto& m = CheckModule(L, 1, fn);
  std::shared_ptr<LTape> tape;
  Var x = CheckVar(L, 2, fn, &tape);
  nn::Ctx ctx;
  if (!lua_isnoneornil(L, 3)) {
    Options o(L, 3, "m:forward", kForwardKeys);
    ctx.train = o.Boolean("train").value_or(false);
    ctx.frozen = o.Boolean("frozen").value_or(false);
    o.Finish();
  }
  ctx.rng = &m->rng;
  Var y = m->module->Forward(x, ctx);
  bool kept = false;
  for (const auto& k : tape->keep) kept = kept || k == m;
  if (!kept) tape->keep.push_back(m);
  PushVar(L, tape, y);
  return 1;
}

IWM_LUA_FN(l_module_call) {
  const char* fn = "Module:__call";
  CheckArgCount(L, 2, 2, fn);
  auto& m = CheckModule(L, 1, fn);
  auto& t = CheckTensor(L, 2, fn);
  nn::CheckFinite(*t, "Module:__call: input");
  m->infer.Reset();
  m->infer.SetGradEnabled(false);
  Var y = m->module->Forward(m->infer.Input(*t));
  PushTensor(L, y.value());
  return 1;
}

IWM_LUA_FN(l_module_parameters) {
  auto& m = CheckModule(L, 1, "Module:parameters");
  nn::ParameterSet ps = m->module->Parameters();
  lua_createtable(L, 0, static_cast<int>(ps.size()));
  for (size_t i = 0; i < ps.size(); ++i) {
    PushTensor(L, ps[i].value);
    lua_setfield(L, -2, ps.name(i).c_str());
  }
  return 1;
}

IWM_LUA_FN(l_module_num_parameters) {
  lua_pushinteger(L, CheckModule(L, 1, "Module:num_parameters")->module->NumParameters());
  return 1;
}

IWM_LUA_FN(l_module_save) {
  auto& m = CheckModule(L, 1, "Module:save");
  const std::string path = CheckString(L, 2, "Module:save", "path");
  nn::SaveCheckpoint(path, m->module->Parameters(), nullptr, {{"kind", m->kind}});
  return 0;
}

// m:load(path [, {prefix = "dynamics."}]): with a prefix, the module's parameters are the
// file's tensors named prefix + name (e.g. one head of an agent's model.safetensors) and the
// file may hold others.
const OptionKeys kLoadKeys{"m:load", {"prefix"}};
IWM_LUA_FN(l_module_load) {
  const char* fn = "Module:load";
  CheckArgCount(L, 2, 3, fn);
  auto& m = CheckModule(L, 1, fn);
  const std::string path = CheckString(L, 2, fn, "path");
  if (lua_isnoneornil(L, 3)) {
    nn::LoadCheckpoint(path, m->module->Parameters(), nullptr);
    return 0;
  }
  Options o(L, 3, fn, kLoadKeys);
  const std::string prefix = o.String("prefix").value_or("");
  o.Finish();
  nn::LoadParameters(*SafetensorsFile::Open(path), m->module->Parameters(), prefix, true);
  return 0;
}

IWM_LUA_FN(l_module_tostring) {
  auto& m = CheckModule(L, 1, "Module:__tostring");
  lua_pushfstring(L, "%s (%d parameters)", m->kind.c_str(),
                  static_cast<int>(m->module->NumParameters()));
  return 1;
}

// ---- Adam ----
const OptionKeys kAdamKeys{"iwm.nn.adam", {"params", "lr", "beta1", "beta2", "eps", "clip"}};
IWM_LUA_FN(l_adam) {
  const char* fn = "iwm.nn.adam";
  CheckArgCount(L, 1, 1, fn);
  Options o(L, 1, fn, kAdamKeys);
  o.PushRaw("params");
  const int pidx = lua_gettop(L);
  auto box = std::make_shared<LAdam>();
  if (IsType(L, pidx, kModule)) {
    box->modules.push_back(CheckModule(L, pidx, fn));
  } else {
    IWM_CHECK(lua_istable(L, pidx), fn,
              ": option 'params' must be a Module or a list of Modules (got ", TypeName(L, pidx),
              ")");
    for (lua_Integer i = 1; i <= luaL_len(L, pidx); ++i) {
      lua_geti(L, pidx, i);
      box->modules.push_back(CheckModule(L, lua_gettop(L), fn));
      lua_pop(L, 1);
    }
  }
  IWM_CHECK(!box->modules.empty(), fn, ": option 'params' is required (a Module or a list)");
  nn::AdamConfig cfg;
  cfg.beta1 = static_cast<float>(o.Number("beta1").value_or(0.9));
  cfg.beta2 = static_cast<float>(o.Number("beta2").value_or(0.999));
  cfg.eps = static_cast<float>(o.Number("eps").value_or(1e-8));
  const float lr = static_cast<float>(*o.Number("lr", true));
  box->clip = static_cast<float>(o.Number("clip").value_or(0.0));
  o.Finish();
  IWM_CHECK(box->clip >= 0, fn, ": option 'clip' must be >= 0 (got ", box->clip, ")");
  for (size_t i = 0; i < box->modules.size(); ++i) {
    box->params.Append(box->modules[i]->module->Parameters(), std::to_string(i) + ".");
  }
  box->adam = nn::Adam(cfg);
  box->adam.AddGroup(box->params, lr);
  PushShared(L, box, kAdam);
  return 1;
}

IWM_LUA_FN(l_adam_step) {
  auto& a = CheckShared<LAdam>(L, 1, kAdam, "Adam:step");
  const float norm = a->clip > 0 ? nn::ClipGradNorm(a->params, a->clip) : nn::GradNorm(a->params);
  IWM_CHECK(std::isfinite(norm), "Adam:step: gradient norm is not finite (got ", norm,
            "); parameters unchanged");
  a->adam.Step();
  a->adam.ZeroGrad();
  lua_pushnumber(L, norm);
  return 1;
}

IWM_LUA_FN(l_adam_zero_grad) {
  CheckShared<LAdam>(L, 1, kAdam, "Adam:zero_grad")->adam.ZeroGrad();
  return 0;
}

IWM_LUA_FN(l_adam_set_lr) {
  auto& a = CheckShared<LAdam>(L, 1, kAdam, "Adam:set_lr");
  a->adam.SetLr(0, static_cast<float>(CheckNumber(L, 2, "Adam:set_lr", "learning rate")));
  return 0;
}

IWM_LUA_FN(l_adam_lr) {
  lua_pushnumber(L, CheckShared<LAdam>(L, 1, kAdam, "Adam:lr")->adam.lr(0));
  return 1;
}

IWM_LUA_FN(l_adam_steps) {
  lua_pushinteger(L, CheckShared<LAdam>(L, 1, kAdam, "Adam:steps")->adam.steps());
  return 1;
}

}  // namespace

void OpenNnModules(lua_State* L, int module_idx) {
  static const luaL_Reg module_methods[] = {{"forward", l_module_forward},
                                            {"parameters", l_module_parameters},
                                            {"num_parameters", l_module_num_parameters},
                                            {"save", l_module_save},
                                            {"load", l_module_load},
                                            {nullptr, nullptr}};
  static const luaL_Reg module_meta[] = {{"__call", l_module_call}, {nullptr, nullptr}};
  RegisterType<LModule>(L, {kModule, "Module", module_methods, module_meta}, l_module_tostring);

  static const luaL_Reg adam_methods[] = {
      {"step", l_adam_step}, {"zero_grad", l_adam_zero_grad}, {"set_lr", l_adam_set_lr},
      {"lr", l_adam_lr},     {"steps", l_adam_steps},         {nullptr, nullptr}};
  RegisterType<LAdam>(L, {kAdam, "Adam", adam_methods, nullptr});

  static const luaL_Reg fns[] = {{"linear", l_linear}, {"mlp", l_mlp},   {"ensemble", l_ensemble},
                                 {"conv2d", l_conv2d}, {"adam", l_adam}, {nullptr, nullptr}};
  lua_pushvalue(L, module_idx);
  SetFunctions(L, fns);
  lua_pop(L, 1);
}

}  // namespace iwm::bind::nn_bind
