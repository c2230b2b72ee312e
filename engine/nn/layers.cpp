#include "nn/layers.h"

#include <cmath>

#include "core/error.h"
#include "core/rng.h"

namespace iwm::nn {

const char* ActName(Act a) {
  switch (a) {
    case Act::kNone:
      return "none";
    case Act::kMish:
      return "mish";
    case Act::kRelu:
      return "relu";
    case Act::kTanh:
      return "tanh";
    case Act::kSimNorm:
      return "simnorm";
  }
  return "?";
}

Act ActFromName(const std::string& name) {
  for (Act a : {Act::kNone, Act::kMish, Act::kRelu, Act::kTanh, Act::kSimNorm}) {
    if (name == ActName(a)) return a;
  }
  Fail("nn: unknown activation '", name, "' (expected none, mish, relu, tanh or simnorm)");
}

// act(layer norm) with the activation fused into the norm's node (tanh is applied after).
Var NormThenAct(Var x, Var gamma, Var beta, Act act, int64_t group) {
  if (act == Act::kTanh) return Tanh(NormActOp(x, gamma, beta, Act::kNone, group));
  return NormActOp(x, gamma, beta, act, group);
}

Var Module::Forward(Var, const Ctx&) { Fail("nn: this module has no Forward"); }

ParameterSet Module::Parameters(const std::string& prefix) {
  ParameterSet s;
  CollectParameters(s, prefix);
  return s;
}

int64_t Module::NumParameters() { return Parameters().NumElements(); }

namespace {
void InitUniform(Tensor& t, float bound, Rng& rng) {
  for (int64_t i = 0; i < t.size(); ++i) t.at(i) = static_cast<float>(rng.Uniform(-bound, bound));
}
void CheckDims(const char* name, int64_t in, int64_t out) {
  IWM_CHECK(in >= 1 && out >= 1, "nn.", name, ": sizes must be >= 1 (got in=", in, ", out=", out,
            ")");
}
Var Dropped(Var y, float p, const Ctx& ctx, const char* who) {
  if (!ctx.train || p <= 0.0f) return y;
  IWM_CHECK(ctx.rng != nullptr, "nn.", who, ": dropout in training mode needs an Rng (Ctx::rng)");
  return Dropout(y, p, *ctx.rng);
}
}  // namespace

// ---- Linear ----
Linear::Linear(int64_t in, int64_t out, Rng& rng, LinearInit init, bool bias)
    : weight("weight", {out, in}, out, in),
      bias("bias", {bias ? out : 0}, 1, bias ? out : 0),
      in_(in),
      out_(out),
      has_bias_(bias) {
  CheckDims("linear", in, out);
  if (init == LinearInit::kNormal002) {
    for (int64_t i = 0; i < weight.value.size(); ++i) weight.value.at(i) = 0.02f * rng.NormalF();
  } else if (init == LinearInit::kTorchDefault) {
    const float bound = 1.0f / std::sqrt(static_cast<float>(in));
    InitUniform(weight.value, bound, rng);
    InitUniform(this->bias.value, bound, rng);
  }
}

Var Linear::Forward(Var x, const Ctx& ctx) {
  IWM_CHECK(x.valid(), "nn.linear: input is an empty Var");
  Tape& t = *x.tape;
  Var w = t.Param(weight, ctx.frozen);
  Var b = has_bias_ ? t.Param(bias, ctx.frozen) : Var{};
  return LinearOp(x, w, b);
}

void Linear::CollectParameters(ParameterSet& out, const std::string& prefix) {
  out.Add(weight, prefix + "weight");
  if (has_bias_) out.Add(bias, prefix + "bias");
}

// ---- Conv2d ----
Conv2d::Conv2d(int in_channels, int out_channels, int kernel, int stride, Rng& rng, Act act)
    : weight("weight", {out_channels, in_channels, kernel, kernel}, out_channels,
             int64_t{in_channels} * kernel * kernel),
      bias("bias", {out_channels}, 1, out_channels),
      in_c_(in_channels),
      out_c_(out_channels),
      kernel_(kernel),
      stride_(stride),
      act_(act) {
  IWM_CHECK(act == Act::kNone || act == Act::kRelu, "nn.conv2d: activation ", ActName(act),
            " cannot be fused (expected none or relu)");
  IWM_CHECK(in_channels >= 1 && out_channels >= 1 && kernel >= 1 && stride >= 1,
            "nn.conv2d: channels, kernel and stride must be >= 1 (got ", in_channels, ", ",
            out_channels, ", ", kernel, ", ", stride, ")");
  const float bound = 1.0f / std::sqrt(static_cast<float>(in_channels * kernel * kernel));
  InitUniform(weight.value, bound, rng);
  InitUniform(bias.value, bound, rng);
}

Var Conv2d::Forward(Var x, const Ctx& ctx) {
  IWM_CHECK(x.valid(), "nn.conv2d: input is an empty Var");
  IWM_CHECK(x.value().is_image() && x.value().channels() == in_c_, "nn.conv2d: input ",
            x.value().ShapeString(), " (expected an image batch with ", in_c_, " channels)");
  Tape& t = *x.tape;
  return Conv2dOp(x, t.Param(weight, ctx.frozen), t.Param(bias, ctx.frozen), kernel_, stride_,
                  act_ == Act::kRelu);
}

void Conv2d::CollectParameters(ParameterSet& out, const std::string& prefix) {
  out.Add(weight, prefix + "weight");
  out.Add(bias, prefix + "bias");
}

// ---- LayerNorm ----
LayerNorm::LayerNorm(int64_t dim, int64_t groups)
    : weight("weight", groups == 1 ? std::vector<int64_t>{dim} : std::vector<int64_t>{groups, dim},
             1, dim * groups),
      bias("bias", groups == 1 ? std::vector<int64_t>{dim} : std::vector<int64_t>{groups, dim}, 1,
           dim * groups),
      dim_(dim),
      groups_(groups) {
  CheckDims("layer_norm", dim, groups);
  weight.value.Fill(1.0f);
}

Var LayerNorm::Forward(Var x, const Ctx& ctx) {
  IWM_CHECK(x.valid(), "nn.layer_norm: input is an empty Var");
  Tape& t = *x.tape;
  return NormThenAct(x, t.Param(weight, ctx.frozen), t.Param(bias, ctx.frozen), Act::kNone, dim_);
}

void LayerNorm::CollectParameters(ParameterSet& out, const std::string& prefix) {
  out.Add(weight, prefix + "weight");
  out.Add(bias, prefix + "bias");
}

// ---- Mlp ----
Mlp::Mlp(const MlpConfig& config, Rng& rng) : config_(config) {
  CheckDims("mlp", config.in, config.out);
  IWM_CHECK(config.dropout >= 0.0f && config.dropout < 1.0f, "nn.mlp: dropout ", config.dropout,
            " out of range (expected [0, 1))");
  IWM_CHECK(config.out_act != Act::kSimNorm || config.out % 8 == 0,
            "nn.mlp: SimNorm output needs a multiple of 8 features (got ", config.out, ")");
  std::vector<LayerSpec> layers;
  int64_t in = config.in;
  for (int64_t h : config.hidden) {
    CheckDims("mlp", in, h);
    layers.push_back({int(in), int(h), true, Act::kMish});
    in = h;
  }
  const bool normed = config.out_act != Act::kNone;
  layers.push_back({int(in), int(config.out), normed,
                    normed && config.out_act != Act::kTanh ? config.out_act : Act::kNone});
  block_.Create(&store_, "", std::move(layers), 8);
  store_.Allocate();
  // A zeroed normed output layer still draws its weights first (iwm.nn always did).
  block_.Init(rng, config.zero_init_output && !normed);
  if (config.zero_init_output && normed) store_.param(block_.ids().back().w).value.SetZero();
}

Var Mlp::Forward(Var x, const Ctx& ctx) {
  IWM_CHECK(x.valid() && x.cols() == config_.in, "nn.mlp: input has ", x.valid() ? x.cols() : 0,
            " features (expected ", config_.in, ")");
  size_t frozen = 0;
  for (size_t i = 0; i < store_.params().size(); ++i) frozen += store_.param(int(i)).frozen;
  IWM_CHECK(frozen == 0 || frozen == store_.params().size(), "nn.mlp: ", frozen, " of its ",
            store_.params().size(), " parameters are frozen (expected all or none)");
  const bool drop = ctx.train && config_.dropout > 0.0f && !config_.hidden.empty();
  IWM_CHECK(!drop || ctx.rng != nullptr,
            "nn.mlp: dropout in training mode needs an Rng (Ctx::rng)");
  Var y = MlpBlockOp(block_, x, !ctx.frozen && frozen == 0, nullptr, drop ? ctx.rng : nullptr,
                     config_.dropout);
  return config_.out_act == Act::kTanh ? Tanh(y) : y;
}

void Mlp::CollectParameters(ParameterSet& out, const std::string& prefix) {
  for (size_t i = 0; i < store_.params().size(); ++i) {
    out.Add(store_.param(int(i)), prefix + store_.params()[i].name);
  }
}

// ---- Ensemble ----
namespace {
std::vector<int64_t> Shape2(int64_t k, int64_t n) { return {k, n}; }
}  // namespace

Ensemble::Ensemble(int members, const MlpConfig& config, Rng& rng) : k_(members), config_(config) {
  IWM_CHECK(members >= 1, "nn.ensemble: members must be >= 1 (got ", members, ")");
  std::vector<int64_t> dims{config.in};
  for (int64_t h : config.hidden) dims.push_back(h);
  dims.push_back(config.out);
  const size_t nl = dims.size() - 1;
  layers_.reserve(nl);
  const int64_t K = members;
  for (size_t i = 0; i < nl; ++i) {
    const int64_t in = dims[i], out = dims[i + 1];
    const std::string p = std::to_string(i) + ".";
    const bool last = i + 1 == nl;
    const bool normed = !last || config.out_act != Act::kNone;
    layers_.push_back(Layer{
        Parameter(p + "weight", {K, out, in}, K * out, in),
        Parameter(p + "bias", Shape2(K, out), 1, K * out),
        Parameter(p + "ln.weight", normed ? Shape2(K, out) : Shape2(K, 0), 1, normed ? K * out : 0),
        Parameter(p + "ln.bias", normed ? Shape2(K, out) : Shape2(K, 0), 1, normed ? K * out : 0),
        in, out, normed, last ? config.out_act : Act::kMish, i == 0 ? config.dropout : 0.0f});
  }
  // Member k = an Mlp initialised from rng.Split(k), copied into the stacked layout.
  for (int k = 0; k < members; ++k) {
    Rng member_rng = rng.Split(static_cast<uint64_t>(k));
    Mlp m(config, member_rng);
    ParameterSet ps = m.Parameters();
    for (auto& L : layers_) {
      const std::string base = L.weight.name.substr(0, L.weight.name.size() - 6);  // "i."
      Parameter* w = ps.Find(base + "weight");
      Parameter* b = ps.Find(base + "bias");
      L.weight.value.map().middleRows(k * L.out, L.out) = w->value.map();
      L.bias.value.map().middleCols(k * L.out, L.out) = b->value.map();
      if (L.normed) {
        L.ln_weight.value.map().middleCols(k * L.out, L.out) =
            ps.Find(base + "ln.weight")->value.map();
        L.ln_bias.value.map().middleCols(k * L.out, L.out) = ps.Find(base + "ln.bias")->value.map();
      }
    }
  }
}

Var Ensemble::Forward(Var x, const Ctx& ctx) {
  IWM_CHECK(x.valid() && x.cols() == config_.in, "nn.ensemble: input has ",
            x.valid() ? x.cols() : 0, " features (expected ", config_.in, ")");
  Tape& t = *x.tape;
  for (size_t i = 0; i < layers_.size(); ++i) {
    Layer& L = layers_[i];
    Var w = t.Param(L.weight, ctx.frozen);
    Var b = t.Param(L.bias, ctx.frozen);
    x = i == 0 ? LinearOp(x, w, b) : GroupedLinear(x, w, b, k_);
    if (L.normed) {
      x = Dropped(x, L.dropout, ctx, "ensemble");
      x = NormThenAct(x, t.Param(L.ln_weight, ctx.frozen), t.Param(L.ln_bias, ctx.frozen), L.act,
                      L.out);
    }
  }
  return x;
}

Var Ensemble::Member(Var y, int k) const {
  IWM_CHECK(k >= 0 && k < k_, "nn.ensemble: member ", k, " out of range (expected 0..", k_ - 1,
            ")");
  return SliceCols(y, int64_t{k} * config_.out, config_.out);
}

void Ensemble::CollectParameters(ParameterSet& out, const std::string& prefix) {
  for (auto& L : layers_) {
    out.Add(L.weight, prefix + L.weight.name);
    out.Add(L.bias, prefix + L.bias.name);
    if (L.normed) {
      out.Add(L.ln_weight, prefix + L.ln_weight.name);
      out.Add(L.ln_bias, prefix + L.ln_bias.name);
    }
  }
}

}  // namespace iwm::nn
