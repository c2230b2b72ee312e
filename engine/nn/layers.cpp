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
}  // namespace

// ---- Linear ----
Linear::Linear(int64_t in, int64_t out, Rng& rng, LinearInit init, bool bias) {
  CheckDims("linear", in, out);
  block_.Create(&store_, "", {{int(in), int(out), false, Act::kNone, bias}}, 8);
  store_.Allocate();  // zero-filled: kZero's weight, every init's bias but kTorchDefault's
  Tensor& w = weight().value;
  if (init == LinearInit::kNormal002) {
    for (int64_t i = 0; i < w.size(); ++i) w.at(i) = 0.02f * rng.NormalF();
  } else if (init == LinearInit::kTorchDefault) {
    const float bound = 1.0f / std::sqrt(static_cast<float>(in));
    InitUniform(w, bound, rng);
    if (bias) InitUniform(this->bias().value, bound, rng);
  }
}

Parameter& Linear::bias() {
  IWM_CHECK(has_bias(), "nn.linear: the layer has no bias");
  return store_.param(1);
}

Var Linear::Forward(Var x, const Ctx& ctx) {
  IWM_CHECK(x.valid() && x.cols() == in(), "nn.linear: input has ", x.valid() ? x.cols() : 0,
            " features (expected ", in(), ")");
  return MlpBlockOp(block_, x, !ctx.frozen);
}

void Linear::CollectParameters(ParameterSet& out, const std::string& prefix) {
  out.Add(weight(), prefix + "weight");
  if (has_bias()) out.Add(bias(), prefix + "bias");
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
namespace {
// An Mlp's layers: hidden NormedLinear + Mish, the last plain Linear or NormedLinear(out_act)
// (tanh is a Tanh op after the block).
std::vector<LayerSpec> MlpLayers(const MlpConfig& config, const char* who) {
  CheckDims(who, config.in, config.out);
  IWM_CHECK(config.dropout >= 0.0f && config.dropout < 1.0f, "nn.", who, ": dropout ",
            config.dropout, " out of range (expected [0, 1))");
  IWM_CHECK(config.out_act != Act::kSimNorm || config.out % 8 == 0, "nn.", who,
            ": SimNorm output needs a multiple of 8 features (got ", config.out, ")");
  std::vector<LayerSpec> layers;
  int64_t in = config.in;
  for (int64_t h : config.hidden) {
    CheckDims(who, in, h);
    layers.push_back({int(in), int(h), true, Act::kMish});
    in = h;
  }
  const bool normed = config.out_act != Act::kNone;
  layers.push_back({int(in), int(config.out), normed,
                    normed && config.out_act != Act::kTanh ? config.out_act : Act::kNone});
  return layers;
}

// TD-MPC2's init of an Mlp; a zeroed normed output layer still draws its weights first (as
// iwm.nn always did).
void InitMlp(MlpBlock& block, const MlpConfig& config, Rng& rng) {
  const bool normed = config.out_act != Act::kNone;
  block.Init(rng, config.zero_init_output && !normed);
  if (config.zero_init_output && normed) {
    const LayerSpec& last = block.layers().back();
    std::fill(block.weight(block.layers().size() - 1),
              block.weight(block.layers().size() - 1) + int64_t(last.out) * last.in, 0.0f);
  }
}

// The dropout Rng of a training call, or null.
Rng* DropRng(const MlpConfig& config, const Ctx& ctx, const char* who) {
  const bool drop = ctx.train && config.dropout > 0.0f && !config.hidden.empty();
  IWM_CHECK(!drop || ctx.rng != nullptr, "nn.", who,
            ": dropout in training mode needs an Rng (Ctx::rng)");
  return drop ? ctx.rng : nullptr;
}
}  // namespace

Mlp::Mlp(const MlpConfig& config, Rng& rng) : config_(config) {
  block_.Create(&store_, "", MlpLayers(config, "mlp"), 8);
  store_.Allocate();
  InitMlp(block_, config, rng);
}

Var Mlp::Forward(Var x, const Ctx& ctx) {
  IWM_CHECK(x.valid() && x.cols() == config_.in, "nn.mlp: input has ", x.valid() ? x.cols() : 0,
            " features (expected ", config_.in, ")");
  Var y =
      MlpBlockOp(block_, x, !ctx.frozen, nullptr, DropRng(config_, ctx, "mlp"), config_.dropout);
  return config_.out_act == Act::kTanh ? Tanh(y) : y;
}

void Mlp::CollectParameters(ParameterSet& out, const std::string& prefix) {
  out.Append(store_.Parameters(), prefix);
}

// ---- Conv2d ----
Conv2d::Conv2d(int in_channels, int out_channels, int kernel, int stride, Rng& rng, Act act)
    : in_c_(in_channels), out_c_(out_channels), kernel_(kernel), stride_(stride), act_(act) {
  IWM_CHECK(act == Act::kNone || act == Act::kRelu, "nn.conv2d: activation ", ActName(act),
            " cannot be fused (expected none or relu)");
  IWM_CHECK(in_channels >= 1 && out_channels >= 1 && kernel >= 1 && stride >= 1,
            "nn.conv2d: channels, kernel and stride must be >= 1 (got ", in_channels, ", ",
            out_channels, ", ", kernel, ", ", stride, ")");
  stack_.Create(&store_, "", {{in_channels, out_channels, kernel, stride, act == Act::kRelu}},
                kernel, kernel, 0, 0);
  store_.Allocate();
  stack_.Init(rng);
}

Var Conv2d::Forward(Var x, const Ctx& ctx) {
  IWM_CHECK(x.valid(), "nn.conv2d: input is an empty Var");
  const Tensor& xv = x.value();
  IWM_CHECK(xv.is_image() && xv.channels() == in_c_, "nn.conv2d: input ", xv.ShapeString(),
            " (expected an image batch with ", in_c_, " channels)");
  stack_.SetInput(xv.height(), xv.width());
  Var y = ConvStackOp(stack_, x, !ctx.frozen);
  x.tape->MutableValue(y).SetImageShape(out_c_, stack_.out_h(), stack_.out_w());
  return y;
}

void Conv2d::CollectParameters(ParameterSet& out, const std::string& prefix) {
  out.Add(weight(), prefix + "weight");
  out.Add(bias(), prefix + "bias");
}

// ---- Ensemble ----
Ensemble::Ensemble(int members, const MlpConfig& config, Rng& rng) : k_(members), config_(config) {
  IWM_CHECK(members >= 1, "nn.ensemble: members must be >= 1 (got ", members, ")");
  MlpBlock stacked;
  stacked.Create(&store_, "", MlpLayers(config, "ensemble"), 8, 0, members);
  store_.Allocate();
  outs_.resize(members);
  for (int k = 0; k < members; ++k) {
    blocks_.push_back(stacked.Member(k));
    Rng member_rng = rng.Split(static_cast<uint64_t>(k));
    InitMlp(blocks_.back(), config, member_rng);
  }
}

Var Ensemble::Forward(Var x, const Ctx& ctx) {
  IWM_CHECK(x.valid() && x.cols() == config_.in, "nn.ensemble: input has ",
            x.valid() ? x.cols() : 0, " features (expected ", config_.in, ")");
  Rng* drop = DropRng(config_, ctx, "ensemble");
  for (int k = 0; k < k_; ++k) {
    outs_[k] = MlpBlockOp(blocks_[k], x, !ctx.frozen, nullptr, drop, config_.dropout);
    if (config_.out_act == Act::kTanh) outs_[k] = Tanh(outs_[k]);
  }
  return Concat(outs_.data(), outs_.size());
}

Var Ensemble::Member(Var y, int k) const {
  IWM_CHECK(k >= 0 && k < k_, "nn.ensemble: member ", k, " out of range (expected 0..", k_ - 1,
            ")");
  return SliceCols(y, int64_t{k} * config_.out, config_.out);
}

void Ensemble::CollectParameters(ParameterSet& out, const std::string& prefix) {
  out.Append(store_.Parameters(), prefix);
}

}  // namespace iwm::nn
