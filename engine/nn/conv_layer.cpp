#include "nn/conv_layer.h"

#include <algorithm>
#include <cstring>

#include "nn/block.h"
#include "nn/conv_winograd.h"
#include "nn/parallel.h"

namespace iwm::nn {

ConvLayer::ConvLayer(int ci, int h, int w, int co, int k, int s, bool direct, bool winograd)
    : ci_(ci), h_(h), w_(w), co_(co), k_(k), s_(s), oh_((h - k) / s + 1), ow_((w - k) / s + 1) {
  // The direct and Winograd kernels take square images (ConvGeom has one size).
  if (!direct || h != w || !DirectConvSupported(co)) return;
  fwd_ = Path::kDirect;
  if (ci % 16 == 0 || (ci == 1 && k == 7)) wgrad_ = Path::kDirect;
  if (ci % 16 == 0) dgrad_ = Path::kDirect;
  if (winograd && WinogradSupported(Geom())) fwd_ = wgrad_ = dgrad_ = Path::kWinograd;
}

ConvGeom ConvLayer::Geom() const { return ConvGeom{k_, s_, ci_, h_, oh_, co_}; }

// Layout: wp [co][ky][kx][ci], then wt [ky][kx][ci][co] (direct forward) or the Winograd
// transformed weights.
int64_t ConvLayer::PreparedFloats() const {
  const int64_t wp = co_ * taps();
  if (fwd_ == Path::kDirect) return 2 * wp;
  if (fwd_ == Path::kWinograd) return wp + int64_t(WinogradWeightSize(Geom()));
  return wp;
}

void ConvLayer::Prepare(const float* w, float* prep) const {
  const int k = k_, ci = ci_;
  const size_t kk = size_t(taps());
  float* wp = prep;
  for (int o = 0; o < co_; ++o)
    for (int c = 0; c < ci; ++c)
      for (int y = 0; y < k; ++y)
        for (int x = 0; x < k; ++x)
          wp[((size_t(o) * k + y) * k + x) * ci + c] = w[((size_t(o) * ci + c) * k + y) * k + x];
  float* rest = prep + co_ * kk;
  if (fwd_ == Path::kDirect) {
    for (int o = 0; o < co_; ++o)
      for (size_t j = 0; j < kk; ++j) rest[j * co_ + o] = wp[size_t(o) * kk + j];
  } else if (fwd_ == Path::kWinograd) {
    WinogradTransformWeights(Geom(), w, rest);
  }
}

int64_t ConvLayer::BackwardPreparedFloats() const {
  return dgrad_ == Path::kWinograd ? int64_t(WinogradBackwardWeightSize(Geom())) : 0;
}

void ConvLayer::PrepareBackward(const float* w, float* prep_back) const {
  if (dgrad_ == Path::kWinograd) WinogradTransformBackwardWeights(Geom(), w, prep_back);
}

int64_t ConvLayer::WorkFloats(int n, bool input_grad) const {
  const int64_t cols = int64_t{n} * oh_ * ow_ * taps();
  int64_t f = 0;
  if (fwd_ == Path::kGemm || wgrad_ == Path::kGemm) f = cols;
  if (fwd_ == Path::kGemm && co_ < 16) f += int64_t{n} * out_floats();
  if (input_grad && dgrad_ == Path::kGemm) f = std::max(f, cols);
  if (fwd_ == Path::kWinograd) {
    f = std::max<int64_t>(f, WinogradScratchSize(Geom()));  // forward and weight gradient
    if (input_grad) f = std::max<int64_t>(f, WinogradBackwardScratchSize(Geom()));
  }
  return f;
}

int64_t ConvLayer::GradFloats() const {
  const int64_t dw_db = co_ * taps() + co_;
  return wgrad_ == Path::kWinograd ? dw_db + int64_t(WinogradGradAccSize(Geom())) : dw_db;
}

// f(image offset, patch offset) for every run of k * ci contiguous input values in the
// patch matrix: rows (image, oy, ox), one run per kernel row ky.
template <class F>
void ConvLayer::ForPatchRuns(int n, F&& f) const {
  const size_t isz = size_t(in_floats()), kk = size_t(taps()), kc = size_t(k_) * ci_;
  for (int b = 0; b < n; ++b)
    for (int oy = 0; oy < oh_; ++oy)
      for (int ox = 0; ox < ow_; ++ox)
        for (int ky = 0; ky < k_; ++ky)
          f(b * isz + (size_t(oy * s_ + ky) * w_ + ox * s_) * ci_,
            ((size_t(b) * oh_ + oy) * ow_ + ox) * kk + ky * kc);
}

void ConvLayer::Im2Col(const float* in, int n, float* col) const {
  const int kc = k_ * ci_;
  ForPatchRuns(n, [&](size_t i, size_t c) {
    if (kc >= 16) {
      std::memcpy(col + c, in + i, sizeof(float) * kc);
    } else {  // one channel: a call per 7 floats costs more than the copy
      for (int j = 0; j < kc; ++j) col[c + j] = in[i + j];
    }
  });
}

void ConvLayer::Col2Im(const float* col, int n, float* din) const {
  const int kc = k_ * ci_;
  std::memset(din, 0, sizeof(float) * size_t(n) * in_floats());
  ForPatchRuns(n, [&](size_t i, size_t c) {
    for (int j = 0; j < kc; ++j) din[i + j] += col[c + j];
  });
}

void ConvLayer::Forward(const float* prep, const float* bias, bool relu, const float* in, int n,
                        float* work, float* out) const {
  static const float kZero[64] = {};  // the bias of the vector kernels when there is none
  const ConvGeom g = Geom();
  const size_t isz = size_t(in_floats()), osz = size_t(out_floats());
  const float* rest = prep + co_ * taps();
  if (fwd_ == Path::kWinograd) {
    for (int b = 0; b < n; ++b)
      WinogradForward(g, in + b * isz, rest, bias ? bias : kZero, relu, work, out + b * osz);
    return;
  }
  if (fwd_ == Path::kDirect) {
    for (int b = 0; b < n; ++b)
      DirectConvForward(g, in + b * isz, rest, bias ? bias : kZero, relu, out + b * osz);
    return;
  }
  const int rows = n * oh_ * ow_, kk = int(taps());
  Im2Col(in, n, work);
  Eigen::Map<Mat> o(out, rows, co_);
  if (co_ < 16) {
    // Few channels: the product's 32-wide column tiles run full as W cols^T (the same sums
    // term by term, so the same bits with the native GEMM), then transposed into place.
    float* t = work + size_t(rows) * kk;
    MatMulABt(co_, rows, kk, prep, kk, work, kk, 0.0f, t, rows);
    o = Eigen::Map<const Mat>(t, co_, rows).transpose();
  } else {
    MatMulABt(rows, co_, kk, work, kk, prep, kk, 0.0f, out, co_);
  }
  if (bias) o.rowwise() += Eigen::Map<const Vec>(bias, co_).transpose();
  if (relu) o = o.cwiseMax(0.0f);
}

void ConvLayer::AccumulateGrad(const float* in, const float* dout, int n, float* work,
                               float* acc) const {
  const ConvGeom g = Geom();
  const size_t isz = size_t(in_floats()), osz = size_t(out_floats());
  const int rows = n * oh_ * ow_, kk = int(taps());
  float* db = acc + size_t(co_) * kk;
  if (wgrad_ == Path::kWinograd) {
    for (int b = 0; b < n; ++b)
      WinogradWeightGradAccumulate(g, in + b * isz, dout + b * osz, work, db + co_);
  } else if (wgrad_ == Path::kDirect) {
    for (int b = 0; b < n; ++b) DirectConvWeightGrad(g, in + b * isz, dout + b * osz, acc);
  } else {
    Im2Col(in, n, work);
    MatMulAtB(co_, kk, rows, dout, co_, work, kk, 1.0f, acc, kk);
  }
  VecMap(db, co_) += Eigen::Map<const Mat>(dout, rows, co_).colwise().sum().transpose();
}

void ConvLayer::BackwardData(const float* prep, const float* prep_back, const float* dout, int n,
                             float* work, float* din) const {
  const ConvGeom g = Geom();
  const size_t isz = size_t(in_floats()), osz = size_t(out_floats());
  if (dgrad_ == Path::kWinograd) {
    for (int b = 0; b < n; ++b)
      WinogradBackwardData(g, dout + b * osz, prep_back, work, din + b * isz);
  } else if (dgrad_ == Path::kDirect) {
    for (int b = 0; b < n; ++b) DirectConvBackwardData(g, dout + b * osz, prep, din + b * isz);
  } else {
    const int rows = n * oh_ * ow_, kk = int(taps());
    MatMulAB(rows, kk, co_, dout, co_, prep, kk, 0.0f, work, kk);
    Col2Im(work, n, din);
  }
}

void ConvLayer::AddGrad(float* acc, float* gw, float* gb) const {
  const int k = k_, ci = ci_, kk = int(taps());
  if (wgrad_ == Path::kWinograd)
    WinogradWeightGradFinish(Geom(), acc + size_t(co_) * kk + co_, acc);
  if (gw) {
    for (int o = 0; o < co_; ++o)
      for (int c = 0; c < ci; ++c)
        for (int y = 0; y < k; ++y)
          for (int x = 0; x < k; ++x)
            gw[((size_t(o) * ci + c) * k + y) * k + x] +=
                acc[size_t(o) * kk + (y * k + x) * ci + c];
  }
  if (gb) {
    for (int o = 0; o < co_; ++o) gb[o] += acc[size_t(co_) * kk + o];
  }
}

void ChwToHwc(const float* chw, int c, int64_t hw, float* hwc) {
  if (c == 1) return static_cast<void>(std::memcpy(hwc, chw, sizeof(float) * hw));
  for (int64_t p = 0; p < hw; ++p)
    for (int ch = 0; ch < c; ++ch) hwc[p * c + ch] = chw[ch * hw + p];
}

void HwcToChw(const float* hwc, int c, int64_t hw, float* chw, bool add) {
  for (int64_t p = 0; p < hw; ++p)
    for (int ch = 0; ch < c; ++ch) {
      float& d = chw[ch * hw + p];
      d = add ? d + hwc[p * c + ch] : hwc[p * c + ch];
    }
}

void ReluGradMask(const float* y, int64_t n, float* d) {
  for (int64_t i = 0; i < n; ++i)
    if (y[i] <= 0.0f) d[i] = 0.0f;
}

}  // namespace iwm::nn
