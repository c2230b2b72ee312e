// Lua module iwm.nn: tensors, a tape, layers, losses and Adam, enough to build and train a
// network in the REPL (docs/nn.md). Exports:
//   iwm.nn.tensor(rows)              Tensor from a table of rows {{1, 2}, {3, 4}} (or a flat
//                                    table of numbers: one row)
//   iwm.nn.tensor{rows=, cols=, data=, image=}  Tensor rows x cols from a flat row-major data
//                                    table (zeros without data); image = {c, h, w}
//   iwm.nn.zeros(rows, cols)         Tensor of zeros
//   iwm.nn.randn(rows, cols [, seed]) Tensor of standard normals (seeded)
//   t:shape()                        rows, cols (and c, h, w for images)
//   t:get(r, c) / t:set(r, c, v)     element access, 1-based
//   t:to_table()                     table of rows;  t:flat() flat table;  #t rows
//   iwm.nn.tape()                    a Tape: tape:input(t [, requires_grad]) -> Var,
//                                    tape:backward(loss), tape:reset(), tape:set_grad(bool),
//                                    tape:size()
//   v:value(), v:grad()              Tensor copies of a Var's value and gradient
//   v:shape()                        rows, cols
//   v:relu() :tanh() :sigmoid() :exp() :log() :softplus() :mish() :square()
//   v:simnorm([group]) :softmax([group]) :log_softmax([group]) :layer_norm([group])
//   v:sum() :mean() :sum_rows() :mean_rows() :scale(s) :slice(first, count) :stop_gradient()
//   v + w, v - w, v * w, v * s, s * v, v + s, -v   element-wise (w may be one row)
//   v:slice_rows(first, count)       rows first..first+count-1 (the batch axis)
//   iwm.nn.concat{v1, v2, ...}       concatenation on the feature axis
//   iwm.nn.stack_rows{v1, v2, ...}   concatenation on the batch axis (v1's rows first)
//   iwm.nn.mse(a, b)                 mean squared error (1 x 1 Var)
//   iwm.nn.cross_entropy(logits, target) per-row soft-target cross-entropy ([B, 1] Var)
//   iwm.nn.two_hot_cross_entropy(logits, targets [, {bins=, vmin=, vmax=}])  per-row two-hot
//                                    cross-entropy of [B, 1] scalar targets: the world model's
//                                    reward and value loss (default 101 bins on [-10, 10])
//   iwm.nn.two_hot_decode(logits [, {bins=, vmin=, vmax=}])  per-row symexp of the expected
//                                    bin: the world model's reward and Q read-out ([B, 1] Var)
//   iwm.nn.squashed_gaussian(out, eps, lo, hi)  the policy's sample from its head's [mu | x]
//                                    ([B, 2A]) and noise eps ([B, A]): [a | log sigma], a =
//                                    tanh(mu + sigma eps), log sigma = lo + (hi-lo)/2 (tanh x + 1)
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "bind/bind_nn_internal.h"
#include "bind/modules.h"
#include "bind/runtime.h"
#include "core/error.h"
#include "core/rng.h"
#include "nn/nn.h"

namespace iwm::bind {
namespace nn_bind {

using nn::Tensor;
using nn::Var;

const std::shared_ptr<Tensor>& CheckTensor(lua_State* L, int idx, const char* fn) {
  return CheckShared<Tensor>(L, idx, kTensor, fn);
}

void PushTensor(lua_State* L, Tensor t) {
  PushShared(L, std::make_shared<Tensor>(std::move(t)), kTensor);
}

Var CheckVar(lua_State* L, int idx, const char* fn, std::shared_ptr<LTape>* tape_out) {
  const auto& v = CheckShared<LVar>(L, idx, kVar, fn);
  IWM_CHECK(v->generation == v->tape->generation, fn, ": argument ", idx,
            " is a stale Var (its tape was reset since)");
  if (tape_out) *tape_out = v->tape;
  return Var{&v->tape->tape, v->id};
}

void PushVar(lua_State* L, const std::shared_ptr<LTape>& tape, Var v) {
  PushShared(L, std::make_shared<LVar>(LVar{tape, tape->generation, v.id}), kVar);
}

}  // namespace nn_bind

namespace {

using namespace nn_bind;
using nn::Tensor;
using nn::Var;

// ---- tensors ----
Tensor TensorFromRows(lua_State* L, int idx, const char* fn) {
  const lua_Integer n = luaL_len(L, idx);
  IWM_CHECK(n >= 1, fn, ": empty table (expected rows of numbers)");
  lua_geti(L, idx, 1);
  const bool nested = lua_istable(L, -1);
  lua_pop(L, 1);
  if (!nested) {
    std::vector<double> v = CheckNumberArray(L, idx, fn, "values");
    Tensor t(1, static_cast<int64_t>(v.size()));
    for (size_t i = 0; i < v.size(); ++i) t.at(i) = static_cast<float>(v[i]);
    return t;
  }
  Tensor t;
  for (lua_Integer r = 1; r <= n; ++r) {
    lua_geti(L, idx, r);
    IWM_CHECK(lua_istable(L, -1), fn, ": row ", r, " is a ", TypeName(L, -1),
              " (expected a table of numbers)");
    std::vector<double> row = CheckNumberArray(L, lua_gettop(L), fn, "row");
    lua_pop(L, 1);
    if (r == 1) t = Tensor(n, static_cast<int64_t>(row.size()));
    IWM_CHECK(static_cast<int64_t>(row.size()) == t.cols(), fn, ": row ", r, " has ", row.size(),
              " values (expected ", t.cols(), " like row 1)");
    for (size_t c = 0; c < row.size(); ++c) t(r - 1, c) = static_cast<float>(row[c]);
  }
  return t;
}

const OptionKeys kTensorKeys{"iwm.nn.tensor", {"rows", "cols", "data", "image"}};
IWM_LUA_FN(l_tensor) {
  const char* fn = "iwm.nn.tensor";
  CheckArgCount(L, 1, 1, fn);
  luaL_checktype(L, 1, LUA_TTABLE);
  lua_getfield(L, 1, "rows");
  const bool opts = !lua_isnil(L, -1);
  lua_pop(L, 1);
  if (!opts) {
    PushTensor(L, TensorFromRows(L, 1, fn));
    return 1;
  }
  Options o(L, 1, fn, kTensorKeys);
  const int64_t rows = *o.Integer("rows", true), cols = *o.Integer("cols", true);
  auto data = o.NumberArray("data");
  auto image = o.NumberArray("image");
  o.Finish();
  IWM_CHECK(rows >= 0 && cols >= 0, fn, ": rows and cols must be >= 0 (got ", rows, ", ", cols,
            ")");
  Tensor t(rows, cols);
  if (data) {
    IWM_CHECK(static_cast<int64_t>(data->size()) == rows * cols, fn, ": data has ", data->size(),
              " values (expected rows*cols = ", rows * cols, ")");
    for (size_t i = 0; i < data->size(); ++i) t.at(i) = static_cast<float>((*data)[i]);
  }
  if (image) {
    IWM_CHECK(image->size() == 3, fn, ": image must be {c, h, w} (got ", image->size(), " values)");
    t.SetImageShape(static_cast<int>((*image)[0]), static_cast<int>((*image)[1]),
                    static_cast<int>((*image)[2]));
  }
  PushTensor(L, std::move(t));
  return 1;
}

IWM_LUA_FN(l_zeros) {
  CheckArgCount(L, 2, 2, "iwm.nn.zeros");
  const int64_t r = CheckInteger(L, 1, "iwm.nn.zeros", "rows");
  const int64_t c = CheckInteger(L, 2, "iwm.nn.zeros", "cols");
  IWM_CHECK(r >= 0 && c >= 0, "iwm.nn.zeros: shape must be >= 0 (got ", r, ", ", c, ")");
  PushTensor(L, Tensor(r, c));
  return 1;
}

IWM_LUA_FN(l_randn) {
  const char* fn = "iwm.nn.randn";
  CheckArgCount(L, 2, 3, fn);
  const int64_t r = CheckInteger(L, 1, fn, "rows"), c = CheckInteger(L, 2, fn, "cols");
  IWM_CHECK(r >= 0 && c >= 0, fn, ": shape must be >= 0 (got ", r, ", ", c, ")");
  Rng rng(lua_isnoneornil(L, 3) ? GlobalSeed()
                                : static_cast<uint64_t>(CheckInteger(L, 3, fn, "seed")));
  Tensor t(r, c);
  for (int64_t i = 0; i < t.size(); ++i) t.at(i) = rng.NormalF();
  PushTensor(L, std::move(t));
  return 1;
}

IWM_LUA_FN(l_tensor_shape) {
  auto& t = CheckTensor(L, 1, "Tensor:shape");
  lua_pushinteger(L, t->rows());
  lua_pushinteger(L, t->cols());
  if (!t->is_image()) return 2;
  lua_pushinteger(L, t->channels());
  lua_pushinteger(L, t->height());
  lua_pushinteger(L, t->width());
  return 5;
}

void CheckIndex(const Tensor& t, int64_t r, int64_t c, const char* fn) {
  IWM_CHECK(r >= 1 && r <= t.rows() && c >= 1 && c <= t.cols(), fn, ": index (", r, ", ", c,
            ") out of range (expected 1..", t.rows(), ", 1..", t.cols(), ")");
}

IWM_LUA_FN(l_tensor_get) {
  auto& t = CheckTensor(L, 1, "Tensor:get");
  const int64_t r = CheckInteger(L, 2, "Tensor:get", "row"),
                c = CheckInteger(L, 3, "Tensor:get", "col");
  CheckIndex(*t, r, c, "Tensor:get");
  lua_pushnumber(L, (*t)(r - 1, c - 1));
  return 1;
}

IWM_LUA_FN(l_tensor_set) {
  auto& t = CheckTensor(L, 1, "Tensor:set");
  const int64_t r = CheckInteger(L, 2, "Tensor:set", "row"),
                c = CheckInteger(L, 3, "Tensor:set", "col");
  CheckIndex(*t, r, c, "Tensor:set");
  (*t)(r - 1, c - 1) = static_cast<float>(CheckNumber(L, 4, "Tensor:set", "value"));
  return 0;
}

IWM_LUA_FN(l_tensor_to_table) {
  auto& t = CheckTensor(L, 1, "Tensor:to_table");
  lua_createtable(L, static_cast<int>(t->rows()), 0);
  for (int64_t r = 0; r < t->rows(); ++r) {
    PushNumberArray(L, t->row(r), static_cast<size_t>(t->cols()));
    lua_seti(L, -2, r + 1);
  }
  return 1;
}

IWM_LUA_FN(l_tensor_flat) {
  auto& t = CheckTensor(L, 1, "Tensor:flat");
  PushNumberArray(L, t->data(), static_cast<size_t>(t->size()));
  return 1;
}

IWM_LUA_FN(l_tensor_len) {
  lua_pushinteger(L, CheckTensor(L, 1, "Tensor:__len")->rows());
  return 1;
}

IWM_LUA_FN(l_tensor_tostring) {
  auto& t = CheckTensor(L, 1, "Tensor:__tostring");
  lua_pushfstring(L, "Tensor%s", t->ShapeString().c_str());
  return 1;
}

// ---- tape ----
IWM_LUA_FN(l_tape) {
  PushShared(L, std::make_shared<LTape>(), kTape);
  return 1;
}

IWM_LUA_FN(l_tape_input) {
  const char* fn = "Tape:input";
  CheckArgCount(L, 2, 3, fn);
  auto& tape = CheckShared<LTape>(L, 1, kTape, fn);
  auto& t = CheckTensor(L, 2, fn);
  nn::CheckFinite(*t, fn);
  const bool rg = lua_isnoneornil(L, 3) ? false : CheckBoolean(L, 3, fn, "requires_grad");
  PushVar(L, tape, tape->tape.Input(*t, rg));
  return 1;
}

IWM_LUA_FN(l_tape_backward) {
  CheckArgCount(L, 2, 2, "Tape:backward");
  auto& tape = CheckShared<LTape>(L, 1, kTape, "Tape:backward");
  std::shared_ptr<LTape> owner;
  Var v = CheckVar(L, 2, "Tape:backward", &owner);
  IWM_CHECK(owner == tape, "Tape:backward: the loss belongs to another tape");
  IWM_CHECK(std::isfinite(v.value().at(0)), "Tape:backward: the loss is not finite (got ",
            v.value().at(0), ")");
  tape->tape.Backward(v);
  return 0;
}

IWM_LUA_FN(l_tape_reset) {
  auto& tape = CheckShared<LTape>(L, 1, kTape, "Tape:reset");
  tape->tape.Reset();
  ++tape->generation;
  tape->keep.clear();
  return 0;
}

IWM_LUA_FN(l_tape_set_grad) {
  auto& tape = CheckShared<LTape>(L, 1, kTape, "Tape:set_grad");
  tape->tape.SetGradEnabled(CheckBoolean(L, 2, "Tape:set_grad", "enabled"));
  return 0;
}

IWM_LUA_FN(l_tape_size) {
  lua_pushinteger(
      L, static_cast<lua_Integer>(CheckShared<LTape>(L, 1, kTape, "Tape:size")->tape.num_nodes()));
  return 1;
}

// ---- vars ----
IWM_LUA_FN(l_var_value) {
  Var v = CheckVar(L, 1, "Var:value");
  PushTensor(L, v.value());
  return 1;
}

IWM_LUA_FN(l_var_grad) {
  Var v = CheckVar(L, 1, "Var:grad");
  PushTensor(L, v.tape->Grad(v));
  return 1;
}

IWM_LUA_FN(l_var_shape) {
  Var v = CheckVar(L, 1, "Var:shape");
  lua_pushinteger(L, v.rows());
  lua_pushinteger(L, v.cols());
  return 2;
}

IWM_LUA_FN(l_var_tostring) {
  Var v = CheckVar(L, 1, "Var:__tostring");
  lua_pushfstring(L, "Var%s", v.value().ShapeString().c_str());
  return 1;
}

// Unary ops with an optional integer argument.
template <Var (*F)(Var)>
int Unary(lua_State* L, const char* fn) {
  std::shared_ptr<LTape> tape;
  Var v = CheckVar(L, 1, fn, &tape);
  PushVar(L, tape, F(v));
  return 1;
}
// Errors name the Lua method (Var:relu), never the C++ op.
#define IWM_NN_UNARY(name, cfn) \
  IWM_LUA_FN(l_##name) { return Unary<cfn>(L, "Var:" #name); }
IWM_NN_UNARY(relu, nn::Relu)
IWM_NN_UNARY(tanh, nn::Tanh)
IWM_NN_UNARY(sigmoid, nn::Sigmoid)
IWM_NN_UNARY(exp, nn::Exp)
IWM_NN_UNARY(log, nn::Log)
IWM_NN_UNARY(softplus, nn::Softplus)
IWM_NN_UNARY(mish, nn::Mish)
IWM_NN_UNARY(square, nn::Square)
IWM_NN_UNARY(sum, nn::Sum)
IWM_NN_UNARY(mean, nn::Mean)
IWM_NN_UNARY(sum_rows, nn::SumRows)
IWM_NN_UNARY(mean_rows, nn::MeanRows)
IWM_NN_UNARY(stop_gradient, nn::StopGradient)

int64_t OptGroup(lua_State* L, int idx, const char* fn, int64_t dflt) {
  return lua_isnoneornil(L, idx) ? dflt : CheckInteger(L, idx, fn, "group");
}

template <Var (*F)(Var, int64_t)>
int Grouped(lua_State* L, const char* fn, int64_t dflt) {
  std::shared_ptr<LTape> tape;
  Var v = CheckVar(L, 1, fn, &tape);
  PushVar(L, tape, F(v, OptGroup(L, 2, fn, dflt)));
  return 1;
}
IWM_LUA_FN(l_simnorm) { return Grouped<nn::SimNorm>(L, "Var:simnorm", 8); }
IWM_LUA_FN(l_softmax) { return Grouped<nn::Softmax>(L, "Var:softmax", 0); }
IWM_LUA_FN(l_log_softmax) { return Grouped<nn::LogSoftmax>(L, "Var:log_softmax", 0); }
IWM_LUA_FN(l_layer_norm) {
  std::shared_ptr<LTape> tape;
  Var v = CheckVar(L, 1, "Var:layer_norm", &tape);
  PushVar(L, tape, nn::LayerNormOp(v, {}, {}, OptGroup(L, 2, "Var:layer_norm", 0)));
  return 1;
}

IWM_LUA_FN(l_scale) {
  std::shared_ptr<LTape> tape;
  Var v = CheckVar(L, 1, "Var:scale", &tape);
  PushVar(L, tape, nn::Scale(v, static_cast<float>(CheckNumber(L, 2, "Var:scale", "factor"))));
  return 1;
}

// v:slice (columns) and v:slice_rows, 1-based.
int Slice(lua_State* L, const char* fn, bool rows) {
  std::shared_ptr<LTape> tape;
  Var v = CheckVar(L, 1, fn, &tape);
  const int64_t first = CheckInteger(L, 2, fn, rows ? "first row" : "first column");
  const int64_t count = CheckInteger(L, 3, fn, "count");
  PushVar(L, tape, rows ? nn::SliceRows(v, first - 1, count) : nn::SliceCols(v, first - 1, count));
  return 1;
}
IWM_LUA_FN(l_slice) { return Slice(L, "Var:slice", false); }
IWM_LUA_FN(l_slice_rows) { return Slice(L, "Var:slice_rows", true); }

// a op b where either side may be a number.
int Arith(lua_State* L, int op, const char* fn) {
  const bool a_num = lua_type(L, 1) == LUA_TNUMBER, b_num = lua_type(L, 2) == LUA_TNUMBER;
  std::shared_ptr<LTape> tape;
  if (a_num || b_num) {
    const float s = static_cast<float>(lua_tonumber(L, a_num ? 1 : 2));
    Var v = CheckVar(L, a_num ? 2 : 1, fn, &tape);
    Var out;
    if (op == 0) out = nn::AddScalar(v, s);
    if (op == 1) out = a_num ? nn::AddScalar(nn::Scale(v, -1.0f), s) : nn::AddScalar(v, -s);
    if (op == 2) out = nn::Scale(v, s);
    PushVar(L, tape, out);
    return 1;
  }
  std::shared_ptr<LTape> tb;
  Var a = CheckVar(L, 1, fn, &tape), b = CheckVar(L, 2, fn, &tb);
  IWM_CHECK(tape == tb, fn, ": operands belong to different tapes");
  PushVar(L, tape, op == 0 ? nn::Add(a, b) : op == 1 ? nn::Sub(a, b) : nn::Mul(a, b));
  return 1;
}
IWM_LUA_FN(l_add) { return Arith(L, 0, "Var:__add"); }
IWM_LUA_FN(l_sub) { return Arith(L, 1, "Var:__sub"); }
IWM_LUA_FN(l_mul) { return Arith(L, 2, "Var:__mul"); }
IWM_LUA_FN(l_unm) {
  std::shared_ptr<LTape> tape;
  Var v = CheckVar(L, 1, "Var:__unm", &tape);
  PushVar(L, tape, nn::Scale(v, -1.0f));
  return 1;
}

// iwm.nn.concat (feature axis) and iwm.nn.stack_rows (batch axis) of a list of Vars.
int Join(lua_State* L, const char* fn, bool rows) {
  CheckArgCount(L, 1, 1, fn);
  luaL_checktype(L, 1, LUA_TTABLE);
  const lua_Integer n = luaL_len(L, 1);
  IWM_CHECK(n >= 1, fn, ": no inputs (expected a list of Vars)");
  std::vector<Var> parts;
  std::shared_ptr<LTape> tape;
  for (lua_Integer i = 1; i <= n; ++i) {
    lua_geti(L, 1, i);
    std::shared_ptr<LTape> ti;
    parts.push_back(CheckVar(L, lua_gettop(L), fn, &ti));
    lua_pop(L, 1);
    if (i == 1) tape = ti;
    IWM_CHECK(ti == tape, fn, ": input ", i, " belongs to another tape");
  }
  PushVar(
      L, tape,
      rows ? nn::StackRows(parts.data(), parts.size()) : nn::Concat(parts.data(), parts.size()));
  return 1;
}
IWM_LUA_FN(l_concat) { return Join(L, "iwm.nn.concat", false); }
IWM_LUA_FN(l_stack_rows) { return Join(L, "iwm.nn.stack_rows", true); }

IWM_LUA_FN(l_mse) {
  CheckArgCount(L, 2, 2, "iwm.nn.mse");
  std::shared_ptr<LTape> tape;
  Var a = CheckVar(L, 1, "iwm.nn.mse", &tape), b = CheckVar(L, 2, "iwm.nn.mse");
  PushVar(L, tape, nn::Mse(a, b));
  return 1;
}

IWM_LUA_FN(l_cross_entropy) {
  CheckArgCount(L, 2, 2, "iwm.nn.cross_entropy");
  std::shared_ptr<LTape> tape;
  Var a = CheckVar(L, 1, "iwm.nn.cross_entropy", &tape), b = CheckVar(L, 2, "iwm.nn.cross_entropy");
  PushVar(L, tape, nn::SoftCrossEntropy(a, b));
  return 1;
}

const OptionKeys kTwoHotKeys{"iwm.nn.two_hot_cross_entropy", {"bins", "vmin", "vmax"}};
const OptionKeys kDecodeKeys{"iwm.nn.two_hot_decode", {"bins", "vmin", "vmax"}};
// The bins of a two-hot call from its optional options table at idx.
nn::TwoHotSpec TwoHotArg(lua_State* L, int idx, const OptionKeys& keys) {
  nn::TwoHotSpec spec;
  if (lua_isnoneornil(L, idx)) return spec;
  Options o(L, idx, keys.fname, keys);
  spec.num_bins = static_cast<int>(o.Integer("bins").value_or(spec.num_bins));
  spec.vmin = static_cast<float>(o.Number("vmin").value_or(spec.vmin));
  spec.vmax = static_cast<float>(o.Number("vmax").value_or(spec.vmax));
  o.Finish();
  return spec;
}

IWM_LUA_FN(l_two_hot_cross_entropy) {
  const char* fn = kTwoHotKeys.fname;
  CheckArgCount(L, 2, 3, fn);
  std::shared_ptr<LTape> tape;
  Var a = CheckVar(L, 1, fn, &tape), b = CheckVar(L, 2, fn);
  PushVar(L, tape, nn::TwoHotCrossEntropy(a, b, TwoHotArg(L, 3, kTwoHotKeys)));
  return 1;
}

IWM_LUA_FN(l_squashed_gaussian) {
  const char* fn = "iwm.nn.squashed_gaussian";
  CheckArgCount(L, 4, 4, fn);
  std::shared_ptr<LTape> tape;
  Var out = CheckVar(L, 1, fn, &tape), eps = CheckVar(L, 2, fn);
  const float lo = static_cast<float>(luaL_checknumber(L, 3));
  const float hi = static_cast<float>(luaL_checknumber(L, 4));
  PushVar(L, tape, nn::SquashedGaussian(out, eps, lo, hi));
  return 1;
}

IWM_LUA_FN(l_two_hot_decode) {
  const char* fn = kDecodeKeys.fname;
  CheckArgCount(L, 1, 2, fn);
  std::shared_ptr<LTape> tape;
  Var a = CheckVar(L, 1, fn, &tape);
  PushVar(L, tape, nn::TwoHotDecode(a, TwoHotArg(L, 2, kDecodeKeys)));
  return 1;
}

}  // namespace

void OpenNn(lua_State* L, int iwm_table) {
  static const luaL_Reg tensor_methods[] = {
      {"shape", l_tensor_shape},       {"get", l_tensor_get},   {"set", l_tensor_set},
      {"to_table", l_tensor_to_table}, {"flat", l_tensor_flat}, {nullptr, nullptr}};
  static const luaL_Reg tensor_meta[] = {{"__len", l_tensor_len}, {nullptr, nullptr}};
  RegisterType<Tensor>(L, {kTensor, "Tensor", tensor_methods, tensor_meta}, l_tensor_tostring);

  static const luaL_Reg tape_methods[] = {{"input", l_tape_input}, {"backward", l_tape_backward},
                                          {"reset", l_tape_reset}, {"set_grad", l_tape_set_grad},
                                          {"size", l_tape_size},   {nullptr, nullptr}};
  RegisterType<LTape>(L, {kTape, "Tape", tape_methods, nullptr});

  static const luaL_Reg var_methods[] = {{"value", l_var_value},
                                         {"grad", l_var_grad},
                                         {"shape", l_var_shape},
                                         {"relu", l_relu},
                                         {"tanh", l_tanh},
                                         {"sigmoid", l_sigmoid},
                                         {"exp", l_exp},
                                         {"log", l_log},
                                         {"softplus", l_softplus},
                                         {"mish", l_mish},
                                         {"square", l_square},
                                         {"sum", l_sum},
                                         {"mean", l_mean},
                                         {"sum_rows", l_sum_rows},
                                         {"mean_rows", l_mean_rows},
                                         {"stop_gradient", l_stop_gradient},
                                         {"simnorm", l_simnorm},
                                         {"softmax", l_softmax},
                                         {"log_softmax", l_log_softmax},
                                         {"layer_norm", l_layer_norm},
                                         {"scale", l_scale},
                                         {"slice", l_slice},
                                         {"slice_rows", l_slice_rows},
                                         {nullptr, nullptr}};
  static const luaL_Reg var_meta[] = {
      {"__add", l_add}, {"__sub", l_sub}, {"__mul", l_mul}, {"__unm", l_unm}, {nullptr, nullptr}};
  RegisterType<LVar>(L, {kVar, "Var", var_methods, var_meta}, l_var_tostring);

  static const luaL_Reg fns[] = {{"tensor", l_tensor},
                                 {"zeros", l_zeros},
                                 {"randn", l_randn},
                                 {"tape", l_tape},
                                 {"concat", l_concat},
                                 {"stack_rows", l_stack_rows},
                                 {"mse", l_mse},
                                 {"cross_entropy", l_cross_entropy},
                                 {"two_hot_cross_entropy", l_two_hot_cross_entropy},
                                 {"two_hot_decode", l_two_hot_decode},
                                 {"squashed_gaussian", l_squashed_gaussian},
                                 {nullptr, nullptr}};
  lua_newtable(L);
  SetFunctions(L, fns);
  nn_bind::OpenNnModules(L, lua_gettop(L));
  lua_setfield(L, iwm_table, "nn");
}

}  // namespace iwm::bind
