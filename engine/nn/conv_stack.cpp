#include "nn/conv_stack.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "core/rng.h"
#include "nn/parallel.h"

namespace iwm::nn {

void ConvStack::Create(ParamStore* store, const std::string& prefix, int image_size, int channels,
                       int simnorm_dim, int group) {
  store_ = store;
  ch_ = channels;
  simnorm_ = simnorm_dim;
  size_[0] = image_size;
  for (int l = 0; l < 4; ++l) {
    cin_[l] = l == 0 ? 1 : ch_;
    size_[l + 1] = (size_[l] - kKernel[l]) / kStride[l] + 1;
    const std::string p = prefix + "conv" + std::to_string(l) + ".";
    wid_[l] = store->Add(p + "weight", {ch_, cin_[l], kKernel[l], kKernel[l]}, group);
    bid_[l] = store->Add(p + "bias", {ch_}, group);
  }
  feat_ = ch_ * size_[4] * size_[4];
}

void ConvStack::Init(Rng& rng) {
  for (int l = 0; l < 4; ++l) {
    const int fan_in = cin_[l] * kKernel[l] * kKernel[l];
    const float bound = 1.0f / std::sqrt(static_cast<float>(fan_in));
    float* w = store_->Value(wid_[l]);
    for (int i = 0; i < ch_ * fan_in; ++i) w[i] = static_cast<float>(rng.Uniform(-bound, bound));
    float* b = store_->Value(bid_[l]);
    for (int i = 0; i < ch_; ++i) b[i] = static_cast<float>(rng.Uniform(-bound, bound));
  }
}

int64_t ConvStack::Macs() const {
  return LayerMacs(0) + LayerMacs(1) + LayerMacs(2) + LayerMacs(3);
}

int64_t ConvStack::LayerMacs(int l) const {
  return int64_t(size_[l + 1]) * size_[l + 1] * ch_ * cin_[l] * kKernel[l] * kKernel[l];
}

void ConvStack::Prepare() {
  work_ = 0;
  for (int l = 0; l < 4; ++l) {
    layer_[l] =
        ConvLayer(cin_[l], size_[l], size_[l], ch_, kKernel[l], kStride[l], direct_, winograd_);
    prep_[l].resize(layer_[l].PreparedFloats());
    layer_[l].Prepare(store_->Value(wid_[l]), prep_[l].data());
    // The first layer's input gradient is never needed.
    work_ = std::max(work_, size_t(layer_[l].WorkFloats(kChunk, l > 0)));
  }
}

bool ConvStack::direct() const { return direct_ && DirectConvSupported(ch_); }

void ConvStack::Forward(const float* x, int n, Mat* out, ConvCache* cache) {
  Prepare();
  const int chunks = (n + kChunk - 1) / kChunk;
  const int nt = PartsFor(chunks, 1);
  if (static_cast<int>(scratch_.size()) < nt) scratch_.resize(nt);
  out->resize(n, feat_);
  if (cache) {
    cache->n = n;
    cache->input.assign(x, x + size_t(n) * size_[0] * size_[0]);
    cache->act.resize(4);
    for (int l = 0; l < 4; ++l) cache->act[l].resize(size_t(n) * layer_[l].out_floats());
  }
  // The direct kernels go image by image through all four layers (the activations of one
  // image stay in cache); im2col + GEMM takes whole chunks (larger products).
  const int step = direct() ? 1 : kChunk;
  const int s4 = size_[4] * size_[4];
  ParallelParts(chunks, 1, [&](int part, int64_t c_begin, int64_t c_end) {
    Scratch& sc = scratch_[part];
    sc.work.resize(work_);
    for (int ck = int(c_begin); ck < int(c_end); ++ck) {
      const int b0 = ck * kChunk, cb = std::min(kChunk, n - b0);
      for (int i0 = 0; i0 < cb; i0 += step) {
        const int nb = std::min(step, cb - i0);
        const float* src = x + size_t(b0 + i0) * size_[0] * size_[0];
        for (int l = 0; l < 4; ++l) {
          const size_t osz = layer_[l].out_floats();
          float* o;
          if (cache) {
            o = cache->act[l].data() + size_t(b0 + i0) * osz;
          } else {
            sc.a[l].resize(step * osz);
            o = sc.a[l].data();
          }
          layer_[l].Forward(prep_[l].data(), store_->Value(bid_[l]), l < 3, src, nb, sc.work.data(),
                            o);
          src = o;
        }
        // NHWC -> NCHW flatten, then SimNorm.
        for (int b = 0; b < nb; ++b) {
          float* dst = out->row(b0 + i0 + b).data();
          HwcToChw(src + size_t(b) * s4 * ch_, ch_, s4, dst);
          SoftmaxGroups(dst, feat_, simnorm_);
        }
      }
    }
  });
  if (cache) cache->out = *out;
}

void ConvStack::Backward(ConvCache& cache, const Eigen::Ref<const Mat>& dy_in) {
  const int n = cache.n;
  const int chunks = (n + kChunk - 1) / kChunk;
  const int nt = PartsFor(chunks, 1);
  if (static_cast<int>(scratch_.size()) < nt) scratch_.resize(nt);
  for (int t = 0; t < nt; ++t)
    for (int l = 0; l < 4; ++l) scratch_[t].acc[l].assign(layer_[l].GradFloats(), 0.0f);
  for (int l = 1; l < 4; ++l) {
    prep_back_[l].resize(layer_[l].BackwardPreparedFloats());
    layer_[l].PrepareBackward(store_->Value(wid_[l]), prep_back_[l].data());
  }
  const int s4 = size_[4] * size_[4];
  // Each part accumulates its chunks' weight gradients in its own buffers; the buffers are
  // summed in part order below (deterministic for a given thread count).
  ParallelParts(chunks, 1, [&](int part, int64_t c_begin, int64_t c_end) {
    Scratch& sc = scratch_[part];
    sc.work.resize(work_);
    for (int ck = int(c_begin); ck < int(c_end); ++ck) {
      const int b0 = ck * kChunk, cb = std::min(kChunk, n - b0);
      // SimNorm backward and NCHW -> NHWC into d[3].
      sc.d[3].resize(size_t(kChunk) * s4 * ch_);
      sc.tmp.resize(feat_);
      for (int b = 0; b < cb; ++b) {
        std::memcpy(sc.tmp.data(), dy_in.row(b0 + b).data(), sizeof(float) * feat_);
        SoftmaxGroupsBackward(cache.out.row(b0 + b).data(), sc.tmp.data(), feat_, simnorm_);
        ChwToHwc(sc.tmp.data(), ch_, s4, sc.d[3].data() + size_t(b) * s4 * ch_);
      }
      for (int l = 3; l >= 0; --l) {
        const size_t isz = layer_[l].in_floats();
        const float* in = l == 0 ? cache.input.data() + size_t(b0) * isz
                                 : cache.act[l - 1].data() + size_t(b0) * isz;
        layer_[l].AccumulateGrad(in, sc.d[l].data(), cb, sc.work.data(), sc.acc[l].data());
        if (l == 0) break;
        sc.d[l - 1].resize(kChunk * isz);
        layer_[l].BackwardData(prep_[l].data(), prep_back_[l].data(), sc.d[l].data(), cb,
                               sc.work.data(), sc.d[l - 1].data());
        ReluGradMask(in, cb * isz, sc.d[l - 1].data());
      }
    }
  });
  // Sum the per-thread accumulators in thread order into the store.
  for (int l = 0; l < 4; ++l)
    for (int t = 0; t < nt; ++t)
      layer_[l].AddGrad(scratch_[t].acc[l].data(), store_->Grad(wid_[l]), store_->Grad(bid_[l]));
}

namespace {
struct ConvOpState : OpState {
  ConvStack* stack = nullptr;
  ConvCache cache;
  Mat out;
};

void ConvStackBackward(Tape&, Node& n) {
  auto& st = *static_cast<ConvOpState*>(n.state);
  st.stack->Backward(st.cache, n.grad.map());
}
}  // namespace

Var ConvStackOp(ConvStack& stack, Var x) {
  IWM_CHECK(x.valid(), "nn.conv_stack: input is an empty Var");
  Tape& t = *x.tape;
  const Tensor& xv = x.value();
  const int s = stack.image_size();
  IWM_CHECK(xv.cols() == int64_t(s) * s, "nn.conv_stack: input has ", xv.cols(),
            " columns (expected ", s, " x ", s, " images)");
  Node& node = t.NewNode("conv_stack", ConvStackBackward, {x});
  node.requires_grad = t.grad_enabled();
  ConvOpState* st = &t.StateOf<ConvOpState>(node, reinterpret_cast<uintptr_t>(&stack), xv.rows());
  st->stack = &stack;
  stack.Forward(xv.data(), static_cast<int>(xv.rows()), &st->out,
                node.requires_grad ? &st->cache : nullptr);
  node.value.Resize(st->out.rows(), st->out.cols());
  node.value.map() = st->out;
  return t.VarOf(node);
}

}  // namespace iwm::nn
