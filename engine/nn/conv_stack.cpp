#include "nn/conv_stack.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "core/rng.h"
#include "nn/op_util.h"
#include "nn/parallel.h"

namespace iwm::nn {

std::vector<ConvSpec> ConvStack::Encoder(int channels) {
  return {{1, channels, 7, 2, true},
          {channels, channels, 5, 2, true},
          {channels, channels, 3, 2, true},
          {channels, channels, 3, 1, false}};
}

void ConvStack::Create(ParamStore* store, const std::string& prefix, std::vector<ConvSpec> layers,
                       int h, int w, int simnorm_dim, int group) {
  IWM_CHECK(!layers.empty(), "ConvStack: no layers");
  store_ = store;
  specs_ = std::move(layers);
  simnorm_ = simnorm_dim;
  const int L = int(specs_.size());
  wid_.resize(L);
  bid_.resize(L);
  prep_.resize(L);
  prep_back_.resize(L);
  for (int l = 0; l < L; ++l) {
    const ConvSpec& c = specs_[l];
    IWM_CHECK(l == 0 || c.ci == specs_[l - 1].co, "ConvStack: layer ", l, " takes ", c.ci,
              " channels (expected ", specs_[l - 1].co, ")");
    const std::string p = prefix + "conv" + std::to_string(l) + ".";
    wid_[l] = store->Add(p + "weight", {c.co, c.ci, c.k, c.k}, group);
    bid_[l] = store->Add(p + "bias", {c.co}, group);
  }
  SetInput(h, w);
}

void ConvStack::SetInput(int h, int w) {
  if (!layer_.empty() && h == h_[0] && w == w_[0]) return;  // built for this size already
  const int L = int(specs_.size());
  h_.assign(L + 1, h);
  w_.assign(L + 1, w);
  layer_.resize(L);
  work_ = work_dx_ = 0;
  for (int l = 0; l < L; ++l) {
    const ConvSpec& c = specs_[l];
    IWM_CHECK(h_[l] >= c.k && w_[l] >= c.k, "nn.conv2d: image ", h_[l], "x", w_[l],
              " is smaller than the kernel ", c.k);
    layer_[l] = ConvLayer(c.ci, h_[l], w_[l], c.co, c.k, c.s, direct_, winograd_);
    h_[l + 1] = layer_[l].oh();
    w_[l + 1] = layer_[l].ow();
    // The first layer's input gradient is formed only for an input that needs one.
    work_ = std::max(work_, size_t(layer_[l].WorkFloats(kChunk, l > 0)));
  }
  work_dx_ = std::max(work_, size_t(layer_[0].WorkFloats(kChunk, true)));
  feat_ = specs_.back().co * h_[L] * w_[L];
  IWM_CHECK(simnorm_ == 0 || feat_ % simnorm_ == 0, "ConvStack: ", feat_,
            " features do not split into SimNorm groups of ", simnorm_);
}

void ConvStack::Init(Rng& rng) {
  for (size_t l = 0; l < specs_.size(); ++l) {
    const ConvSpec& c = specs_[l];
    const int fan_in = c.ci * c.k * c.k;
    const float bound = 1.0f / std::sqrt(static_cast<float>(fan_in));
    float* w = store_->Value(wid_[l]);
    for (int i = 0; i < c.co * fan_in; ++i) w[i] = static_cast<float>(rng.Uniform(-bound, bound));
    float* b = store_->Value(bid_[l]);
    for (int i = 0; i < c.co; ++i) b[i] = static_cast<float>(rng.Uniform(-bound, bound));
  }
}

int64_t ConvStack::Macs() const {
  int64_t m = 0;
  for (size_t l = 0; l < specs_.size(); ++l) m += LayerMacs(int(l));
  return m;
}

int64_t ConvStack::LayerMacs(int l) const {
  const ConvSpec& c = specs_[l];
  return int64_t(h_[l + 1]) * w_[l + 1] * c.co * c.ci * c.k * c.k;
}

void ConvStack::Prepare() {
  for (size_t l = 0; l < specs_.size(); ++l) {
    prep_[l].resize(layer_[l].PreparedFloats());
    layer_[l].Prepare(store_->Value(wid_[l]), prep_[l].data());
  }
}

bool ConvStack::direct() const {
  for (const ConvLayer& l : layer_)
    if (l.forward_path() == ConvLayer::Path::kGemm) return false;
  return true;
}

void ConvStack::set_direct(bool d) {
  direct_ = d;
  layer_.clear();  // rebuilt with the new kernel choice
  SetInput(h_[0], w_[0]);
}

void ConvStack::set_winograd(bool w) {
  winograd_ = w;
  layer_.clear();  // rebuilt with the new kernel choice
  SetInput(h_[0], w_[0]);
}

void ConvStack::Forward(const float* x, int n, float* out, ConvCache* cache) {
  Prepare();
  const int L = int(specs_.size()), ci = specs_[0].ci, co = specs_.back().co;
  const int chunks = (n + kChunk - 1) / kChunk;
  const int nt = PartsFor(chunks, 1);
  if (static_cast<int>(scratch_.size()) < nt) scratch_.resize(nt);
  const size_t isz = size_t(in_dim());
  if (cache) {
    cache->n = n;
    cache->h = h_[0];
    cache->w = w_[0];
    cache->input.resize(size_t(n) * isz);
    cache->act.resize(L);
    for (int l = 0; l < L; ++l) cache->act[l].resize(size_t(n) * layer_[l].out_floats());
  }
  // The direct kernels go image by image through all layers (the activations of one image
  // stay in cache); im2col + GEMM takes whole chunks (larger products).
  const int step = direct() ? 1 : kChunk;
  const int64_t hw = int64_t{h_[0]} * w_[0], ohw = int64_t{h_[L]} * w_[L];
  ParallelParts(chunks, 1, [&](int part, int64_t c_begin, int64_t c_end) {
    Scratch& sc = scratch_[part];
    sc.work.resize(work_);
    sc.a.resize(L);
    for (int ck = int(c_begin); ck < int(c_end); ++ck) {
      const int b0 = ck * kChunk, cb = std::min(kChunk, n - b0);
      for (int i0 = 0; i0 < cb; i0 += step) {
        const int nb = std::min(step, cb - i0);
        const float* src = x + size_t(b0 + i0) * isz;
        if (cache || ci > 1) {  // to channels last (kept for the backward)
          float* hwc = cache ? cache->input.data() + size_t(b0 + i0) * isz
                             : (sc.x.resize(step * isz), sc.x.data());
          for (int b = 0; b < nb; ++b) ChwToHwc(src + b * isz, ci, hw, hwc + b * isz);
          src = hwc;
        }
        for (int l = 0; l < L; ++l) {
          const size_t osz = layer_[l].out_floats();
          float* o;
          if (cache) {
            o = cache->act[l].data() + size_t(b0 + i0) * osz;
          } else {
            sc.a[l].resize(step * osz);
            o = sc.a[l].data();
          }
          layer_[l].Forward(prep_[l].data(), store_->Value(bid_[l]), specs_[l].relu, src, nb,
                            sc.work.data(), o);
          src = o;
        }
        // NHWC -> NCHW flatten, then SimNorm.
        for (int b = 0; b < nb; ++b) {
          float* dst = out + size_t(b0 + i0 + b) * feat_;
          HwcToChw(src + size_t(b) * ohw * co, co, ohw, dst);
          if (simnorm_ > 0) SoftmaxGroups(dst, feat_, simnorm_);
        }
      }
    }
  });
  // The SimNorm backward reads its output.
  if (cache && simnorm_ > 0) cache->out = Eigen::Map<const Mat>(out, n, feat_);
}

void ConvStack::Backward(ConvCache& cache, const Eigen::Ref<const Mat>& dy_in, bool param_grads,
                         float* dx, bool add) {
  if (cache.h != h_[0] || cache.w != w_[0]) {  // a forward of another size since
    SetInput(cache.h, cache.w);
    Prepare();
  }
  const int n = cache.n, L = int(specs_.size()), ci = specs_[0].ci, co = specs_.back().co;
  const int chunks = (n + kChunk - 1) / kChunk;
  const int nt = PartsFor(chunks, 1);
  if (static_cast<int>(scratch_.size()) < nt) scratch_.resize(nt);
  for (int t = 0; t < nt && param_grads; ++t) {
    scratch_[t].acc.resize(L);
    for (int l = 0; l < L; ++l) scratch_[t].acc[l].assign(layer_[l].GradFloats(), 0.0f);
  }
  for (int l = dx ? 0 : 1; l < L; ++l) {
    prep_back_[l].resize(layer_[l].BackwardPreparedFloats());
    layer_[l].PrepareBackward(store_->Value(wid_[l]), prep_back_[l].data());
  }
  const int64_t hw = int64_t{h_[0]} * w_[0], ohw = int64_t{h_[L]} * w_[L];
  const size_t osz = layer_[L - 1].out_floats();
  // Each part accumulates its chunks' weight gradients in its own buffers; the buffers are
  // summed in part order below (deterministic for a given thread count).
  ParallelParts(chunks, 1, [&](int part, int64_t c_begin, int64_t c_end) {
    Scratch& sc = scratch_[part];
    sc.work.resize(dx ? work_dx_ : work_);
    sc.d.resize(L);
    for (int ck = int(c_begin); ck < int(c_end); ++ck) {
      const int b0 = ck * kChunk, cb = std::min(kChunk, n - b0);
      // SimNorm backward and NCHW -> NHWC into d[L - 1].
      sc.d[L - 1].resize(kChunk * osz);
      sc.tmp.resize(feat_);
      for (int b = 0; b < cb; ++b) {
        const float* g = dy_in.row(b0 + b).data();
        if (simnorm_ > 0) {  // on a copy: dy belongs to the caller
          std::memcpy(sc.tmp.data(), g, sizeof(float) * feat_);
          SoftmaxGroupsBackward(cache.out.row(b0 + b).data(), sc.tmp.data(), feat_, simnorm_);
          g = sc.tmp.data();
        }
        ChwToHwc(g, co, ohw, sc.d[L - 1].data() + b * osz);
      }
      if (specs_[L - 1].relu)
        ReluGradMask(cache.act[L - 1].data() + b0 * osz, cb * osz, sc.d[L - 1].data());
      for (int l = L - 1; l >= 0; --l) {
        const size_t isz = layer_[l].in_floats();
        const float* in = l == 0 ? cache.input.data() + size_t(b0) * isz
                                 : cache.act[l - 1].data() + size_t(b0) * isz;
        if (param_grads)
          layer_[l].AccumulateGrad(in, sc.d[l].data(), cb, sc.work.data(), sc.acc[l].data());
        if (l == 0 && !dx) break;
        float* din = l == 0 ? (sc.x.resize(kChunk * isz), sc.x.data())
                            : (sc.d[l - 1].resize(kChunk * isz), sc.d[l - 1].data());
        layer_[l].BackwardData(prep_[l].data(), prep_back_[l].data(), sc.d[l].data(), cb,
                               sc.work.data(), din);
        if (l > 0 && specs_[l - 1].relu) ReluGradMask(in, cb * isz, din);
      }
      for (int b = 0; dx && b < cb; ++b)  // the input gradient back to (C, H, W)
        HwcToChw(sc.x.data() + b * size_t(in_dim()), ci, hw, dx + size_t(b0 + b) * in_dim(), add);
    }
  });
  // Sum the per-thread accumulators in thread order into the store.
  for (int l = 0; l < L && param_grads; ++l)
    for (int t = 0; t < nt; ++t)
      layer_[l].AddGrad(scratch_[t].acc[l].data(), store_->Grad(wid_[l]), store_->Grad(bid_[l]));
}

namespace {
struct ConvOpState : OpState {
  ConvStack* stack = nullptr;
  ConvCache cache;
  bool param_grads = false;
};

void ConvStackBackward(Tape& t, Node& n) {
  auto& st = *static_cast<ConvOpState*>(n.state);
  bool first = false;
  Tensor* dx = detail::Needs(t, n, 0) ? &t.GradTarget(n.inputs[0], &first) : nullptr;
  st.stack->Backward(st.cache, n.grad.map(), st.param_grads, dx ? dx->data() : nullptr, !first);
}
}  // namespace

Var ConvStackOp(ConvStack& stack, Var x, bool param_grads) {
  IWM_CHECK(x.valid(), "nn.conv_stack: input is an empty Var");
  Tape& t = *x.tape;
  const Tensor& xv = x.value();
  IWM_CHECK(xv.cols() == stack.in_dim(), "nn.conv_stack: input has ", xv.cols(),
            " columns (expected images of ", stack.in_dim(), ")");
  Node& node = t.NewNode("conv_stack", ConvStackBackward, {x});
  node.requires_grad = t.grad_enabled() && (node.requires_grad || param_grads);
  ConvOpState* st = &t.StateOf<ConvOpState>(node, reinterpret_cast<uintptr_t>(&stack), xv.rows());
  st->stack = &stack;
  st->param_grads = param_grads && node.requires_grad;
  node.value.Resize(xv.rows(), stack.out_dim());
  stack.Forward(xv.data(), static_cast<int>(xv.rows()), node.value.data(),
                node.requires_grad ? &st->cache : nullptr);
  return t.VarOf(node);
}

}  // namespace iwm::nn
