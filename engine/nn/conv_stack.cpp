#include "nn/conv_stack.h"

#include <cmath>
#include <cstring>

#include "core/rng.h"
#include "nn/conv_direct.h"
#include "nn/parallel.h"

namespace iwm::nn {

namespace {
constexpr int kK[4] = {7, 5, 3, 3};
constexpr int kS[4] = {2, 2, 2, 1};
}  // namespace

void ConvStack::Create(ParamStore* store, const std::string& prefix, int image_size, int channels,
                       int simnorm_dim, int group) {
  store_ = store;
  ch_ = channels;
  simnorm_ = simnorm_dim;
  size_[0] = image_size;
  gsize_ = 0;
  for (int l = 0; l < 4; ++l) {
    cin_[l] = l == 0 ? 1 : ch_;
    size_[l + 1] = (size_[l] - kK[l]) / kS[l] + 1;
    const std::string p = prefix + "conv" + std::to_string(l) + ".";
    wid_[l] = store->Add(p + "weight", {ch_, cin_[l], kK[l], kK[l]}, group);
    bid_[l] = store->Add(p + "bias", {ch_}, group);
    goff_[l] = gsize_;
    gsize_ += size_t(ch_) * cin_[l] * kK[l] * kK[l] + ch_;
  }
  feat_ = ch_ * size_[4] * size_[4];
}

void ConvStack::Init(Rng& rng) {
  for (int l = 0; l < 4; ++l) {
    const int fan_in = cin_[l] * kK[l] * kK[l];
    const float bound = 1.0f / std::sqrt(static_cast<float>(fan_in));
    float* w = store_->Value(wid_[l]);
    for (int i = 0; i < ch_ * fan_in; ++i) w[i] = static_cast<float>(rng.Uniform(-bound, bound));
    float* b = store_->Value(bid_[l]);
    for (int i = 0; i < ch_; ++i) b[i] = static_cast<float>(rng.Uniform(-bound, bound));
  }
}

int64_t ConvStack::Macs() const {
  int64_t m = 0;
  for (int l = 0; l < 4; ++l)
    m += int64_t(size_[l + 1]) * size_[l + 1] * ch_ * cin_[l] * kK[l] * kK[l];
  return m;
}

int64_t ConvStack::LayerMacs(int l) const {
  return int64_t(size_[l + 1]) * size_[l + 1] * ch_ * cin_[l] * kK[l] * kK[l];
}

void ConvStack::PermuteWeights() {
  for (int l = 0; l < 4; ++l) {
    const int k = kK[l], ci = cin_[l];
    wp_[l].resize(size_t(ch_) * k * k * ci);
    const float* w = store_->Value(wid_[l]);
    for (int o = 0; o < ch_; ++o)
      for (int c = 0; c < ci; ++c)
        for (int y = 0; y < k; ++y)
          for (int x = 0; x < k; ++x)
            wp_[l][((size_t(o) * k + y) * k + x) * ci + c] =
                w[((size_t(o) * ci + c) * k + y) * k + x];
    // [ky][kx][ci][co] for the direct forward kernel.
    wt_[l].resize(wp_[l].size());
    const size_t kk = size_t(k) * k * ci;
    for (int o = 0; o < ch_; ++o)
      for (size_t j = 0; j < kk; ++j) wt_[l][j * ch_ + o] = wp_[l][size_t(o) * kk + j];
    if (Winograd(l)) {
      wu_[l].resize(WinogradWeightSize(Geom(l)));
      WinogradTransformWeights(Geom(l), w, wu_[l].data());
    }
  }
}

ConvGeom ConvStack::Geom(int l) const {
  ConvGeom g;
  g.k = kK[l];
  g.s = kS[l];
  g.ci = cin_[l];
  g.hi = size_[l];
  g.ho = size_[l + 1];
  g.co = ch_;
  return g;
}

bool ConvStack::direct() const { return direct_ && DirectConvSupported(ch_); }

bool ConvStack::Winograd(int l) const {
  return winograd_ && direct() && WinogradSupported(Geom(l));
}

ConvStack::Scratch& ConvStack::ThreadScratch(int t) { return scratch_[t]; }

void ConvStack::Im2Col(const float* in, int cb, int l, float* col) const {
  const int k = kK[l], s = kS[l], ci = cin_[l], hi = size_[l], ho = size_[l + 1];
  const int row = k * k * ci;
  for (int b = 0; b < cb; ++b) {
    const float* img = in + size_t(b) * hi * hi * ci;
    for (int oy = 0; oy < ho; ++oy)
      for (int ox = 0; ox < ho; ++ox) {
        float* dst = col + (size_t(b) * ho * ho + size_t(oy) * ho + ox) * row;
        for (int ky = 0; ky < k; ++ky) {
          const float* src = img + (size_t(oy * s + ky) * hi + ox * s) * ci;
          if (k * ci >= 16) {
            std::memcpy(dst + ky * k * ci, src, sizeof(float) * k * ci);
          } else {  // layer 0 (one channel): a call per 7 floats costs more than the copy
            for (int j = 0; j < k * ci; ++j) dst[ky * k * ci + j] = src[j];
          }
        }
      }
  }
}

void ConvStack::Col2Im(const float* col, int cb, int l, float* din) const {
  const int k = kK[l], s = kS[l], ci = cin_[l], hi = size_[l], ho = size_[l + 1];
  const int row = k * k * ci;
  std::memset(din, 0, sizeof(float) * size_t(cb) * hi * hi * ci);
  for (int b = 0; b < cb; ++b) {
    float* img = din + size_t(b) * hi * hi * ci;
    for (int oy = 0; oy < ho; ++oy)
      for (int ox = 0; ox < ho; ++ox) {
        const float* src = col + (size_t(b) * ho * ho + size_t(oy) * ho + ox) * row;
        for (int ky = 0; ky < k; ++ky) {
          float* dst = img + (size_t(oy * s + ky) * hi + ox * s) * ci;
          const float* sr = src + ky * k * ci;
          for (int j = 0; j < k * ci; ++j) dst[j] += sr[j];
        }
      }
  }
}

void ConvStack::Forward(const float* x, int n, Mat* out, ConvCache* cache) {
  PermuteWeights();
  const int chunks = (n + kChunk - 1) / kChunk;
  const int nt = PartsFor(chunks, 1);
  if (static_cast<int>(scratch_.size()) < nt) scratch_.resize(nt);
  out->resize(n, feat_);
  if (cache) {
    cache->n = n;
    cache->input.assign(x, x + size_t(n) * size_[0] * size_[0]);
    cache->act.resize(4);
    for (int l = 0; l < 4; ++l) cache->act[l].resize(size_t(n) * size_[l + 1] * size_[l + 1] * ch_);
  }
  const int s4 = size_[4] * size_[4];
  ParallelParts(chunks, 1, [&](int part, int64_t c_begin, int64_t c_end) {
    Scratch& sc = scratch_[part];
    for (int ck = int(c_begin); ck < int(c_end); ++ck) {
      const int b0 = ck * kChunk, cb = std::min(kChunk, n - b0);
      const float* in = x + size_t(b0) * size_[0] * size_[0];
      if (direct()) {
        // Image by image through all four layers (the activations of one image stay in cache).
        for (int b = 0; b < cb; ++b) {
          const float* src = in + size_t(b) * size_[0] * size_[0];
          for (int l = 0; l < 4; ++l) {
            const size_t osz = size_t(size_[l + 1]) * size_[l + 1] * ch_;
            float* o;
            if (cache) {
              o = cache->act[l].data() + size_t(b0 + b) * osz;
            } else {
              sc.a[l].resize(osz);
              o = sc.a[l].data();
            }
            if (Winograd(l)) {
              sc.wino.resize(WinogradScratchSize(Geom(l)));
              WinogradForward(Geom(l), src, wu_[l].data(), store_->Value(bid_[l]), l < 3,
                              sc.wino.data(), o);
            } else {
              DirectConvForward(Geom(l), src, wt_[l].data(), store_->Value(bid_[l]), l < 3, o);
            }
            src = o;
          }
          const float* fs = src;
          float* dst = out->row(b0 + b).data();
          for (int p = 0; p < s4; ++p)
            for (int c = 0; c < ch_; ++c) dst[size_t(c) * s4 + p] = fs[size_t(p) * ch_ + c];
          SoftmaxGroups(dst, feat_, simnorm_);
        }
        continue;
      }
      for (int l = 0; l < 4; ++l) {
        const int k = kK[l], ho = size_[l + 1];
        const int rows = cb * ho * ho, kk = k * k * cin_[l];
        sc.col.resize(size_t(kChunk) * ho * ho * kk);
        Im2Col(in, cb, l, sc.col.data());
        float* o;
        if (cache) {
          o = cache->act[l].data() + size_t(b0) * ho * ho * ch_;
        } else {
          sc.a[l].resize(size_t(kChunk) * ho * ho * ch_);
          o = sc.a[l].data();
        }
        Eigen::Map<Mat> O(o, rows, ch_);
        MatMulABt(rows, ch_, kk, sc.col.data(), kk, wp_[l].data(), kk, 0.0f, o, ch_);
        O.rowwise() += VecMap(store_->Value(bid_[l]), ch_).transpose();
        if (l < 3) O = O.cwiseMax(0.0f);
        in = o;
      }
      // NHWC -> NCHW flatten, then SimNorm.
      for (int b = 0; b < cb; ++b) {
        const float* src = in + size_t(b) * s4 * ch_;
        float* dst = out->row(b0 + b).data();
        for (int p = 0; p < s4; ++p)
          for (int c = 0; c < ch_; ++c) dst[size_t(c) * s4 + p] = src[size_t(p) * ch_ + c];
        SoftmaxGroups(dst, feat_, simnorm_);
      }
    }
  });
  if (cache) cache->out = *out;
}

void ConvStack::Backward(ConvCache& cache, const Mat& dy_in) {
  const int n = cache.n;
  const int chunks = (n + kChunk - 1) / kChunk;
  const int nt = PartsFor(chunks, 1);
  if (static_cast<int>(scratch_.size()) < nt) scratch_.resize(nt);
  for (int t = 0; t < nt; ++t) scratch_[t].grad.assign(gsize_, 0.0f);
  for (int l = 1; l < 4; ++l)
    if (Winograd(l)) {
      wub_[l].resize(WinogradBackwardWeightSize(Geom(l)));
      WinogradTransformBackwardWeights(Geom(l), store_->Value(wid_[l]), wub_[l].data());
    }
  const int s4 = size_[4] * size_[4];
  // Each part accumulates its chunks' weight gradients in its own buffer; the buffers are
  // summed in part order below (deterministic for a given thread count).
  ParallelParts(chunks, 1, [&](int part, int64_t c_begin, int64_t c_end) {
    Scratch& sc = scratch_[part];
    for (int l = 0; l < 4; ++l)
      if (Winograd(l)) {
        sc.wmw[l].assign(WinogradGradAccSize(Geom(l)), 0.0f);
        const size_t need =
            std::max(WinogradScratchSize(Geom(l)), WinogradBackwardScratchSize(Geom(l)));
        sc.wino.resize(std::max(sc.wino.size(), need));
      }
    for (int ck = int(c_begin); ck < int(c_end); ++ck) {
      const int b0 = ck * kChunk, cb = std::min(kChunk, n - b0);
      // SimNorm backward and NCHW -> NHWC into d[3].
      sc.d[3].resize(size_t(kChunk) * s4 * ch_);
      sc.tmp.resize(feat_);
      for (int b = 0; b < cb; ++b) {
        std::memcpy(sc.tmp.data(), dy_in.row(b0 + b).data(), sizeof(float) * feat_);
        SoftmaxGroupsBackward(cache.out.row(b0 + b).data(), sc.tmp.data(), feat_, simnorm_);
        float* dst = sc.d[3].data() + size_t(b) * s4 * ch_;
        for (int p = 0; p < s4; ++p)
          for (int c = 0; c < ch_; ++c) dst[size_t(p) * ch_ + c] = sc.tmp[size_t(c) * s4 + p];
      }
      for (int l = 3; l >= 0; --l) {
        const int k = kK[l], ho = size_[l + 1], hi = size_[l];
        const int rows = cb * ho * ho, kk = k * k * cin_[l];
        Eigen::Map<Mat> D(sc.d[l].data(), rows, ch_);
        const float* in = l == 0 ? cache.input.data() + size_t(b0) * hi * hi
                                 : cache.act[l - 1].data() + size_t(b0) * hi * hi * ch_;
        if (Winograd(l)) {
          const size_t isz = size_t(hi) * hi * cin_[l], osz = size_t(ho) * ho * ch_;
          for (int b = 0; b < cb; ++b)
            WinogradWeightGradAccumulate(Geom(l), in + b * isz, sc.d[l].data() + b * osz,
                                         sc.wino.data(), sc.wmw[l].data());
        } else if (direct()) {
          const size_t isz = size_t(hi) * hi * cin_[l], osz = size_t(ho) * ho * ch_;
          for (int b = 0; b < cb; ++b)
            DirectConvWeightGrad(Geom(l), in + b * isz, sc.d[l].data() + b * osz,
                                 sc.grad.data() + goff_[l]);
        } else {
          sc.col.resize(size_t(kChunk) * ho * ho * kk);
          Im2Col(in, cb, l, sc.col.data());
          MatMulAtB(ch_, kk, rows, sc.d[l].data(), ch_, sc.col.data(), kk, 1.0f,
                    sc.grad.data() + goff_[l], kk);
        }
        VecMap db(sc.grad.data() + goff_[l] + size_t(ch_) * kk, ch_);
        db += D.colwise().sum().transpose();
        if (l == 0) break;
        if (Winograd(l)) {
          sc.d[l - 1].resize(size_t(kChunk) * hi * hi * ch_);
          for (int b = 0; b < cb; ++b)
            WinogradBackwardData(Geom(l), sc.d[l].data() + size_t(b) * ho * ho * ch_,
                                 wub_[l].data(), sc.wino.data(),
                                 sc.d[l - 1].data() + size_t(b) * hi * hi * ch_);
        } else if (direct()) {
          sc.d[l - 1].resize(size_t(kChunk) * hi * hi * ch_);
          for (int b = 0; b < cb; ++b)
            DirectConvBackwardData(Geom(l), sc.d[l].data() + size_t(b) * ho * ho * ch_,
                                   wp_[l].data(), sc.d[l - 1].data() + size_t(b) * hi * hi * ch_);
        } else {
          sc.dcol.resize(size_t(kChunk) * ho * ho * kk);
          MatMulAB(rows, kk, ch_, sc.d[l].data(), ch_, wp_[l].data(), kk, 0.0f, sc.dcol.data(), kk);
          sc.d[l - 1].resize(size_t(kChunk) * hi * hi * ch_);
          Col2Im(sc.dcol.data(), cb, l, sc.d[l - 1].data());
        }
        float* dd = sc.d[l - 1].data();
        for (size_t i = 0; i < size_t(cb) * hi * hi * ch_; ++i)
          if (in[i] <= 0.0f) dd[i] = 0.0f;
      }
    }
    for (int l = 0; l < 4; ++l)
      if (Winograd(l))
        WinogradWeightGradFinish(Geom(l), sc.wmw[l].data(), sc.grad.data() + goff_[l]);
  });
  // Sum the per-thread accumulators in thread order and un-permute into the store.
  for (int l = 0; l < 4; ++l) {
    const int k = kK[l], ci = cin_[l], kk = k * k * ci;
    float* gw = store_->Grad(wid_[l]);
    float* gb = store_->Grad(bid_[l]);
    for (int t = 0; t < nt; ++t) {
      const float* g = scratch_[t].grad.data() + goff_[l];
      for (int o = 0; o < ch_; ++o)
        for (int c = 0; c < ci; ++c)
          for (int y = 0; y < k; ++y)
            for (int x = 0; x < k; ++x)
              gw[((size_t(o) * ci + c) * k + y) * k + x] +=
                  g[size_t(o) * kk + (y * k + x) * ci + c];
      for (int o = 0; o < ch_; ++o) gb[o] += g[size_t(ch_) * kk + o];
    }
  }
}

}  // namespace iwm::nn
