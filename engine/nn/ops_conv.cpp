// Conv2d (no padding) on ConvLayer (conv_layer.h), and the DrQ shift augment.
// The op's images are [B, C*H*W] in PyTorch's (C, H, W) order; each chunk of samples is
// transposed to channels last at the boundary (input forward; output gradient and, for the
// weight gradient, the input again in the backward) and back (output, input gradient), so
// the op runs the same kernels as the world model's encoder, direct or Winograd when its
// shapes allow. Chunks are split over the pool in static blocks; each worker owns its scratch
// (NHWC chunks, work, a gradient accumulator), and accumulators are summed in worker order,
// so results depend on the thread count only.
#include <algorithm>
#include <cstring>

#include "core/error.h"
#include "core/rng.h"
#include "nn/conv_layer.h"
#include "nn/op_util.h"
#include "nn/ops.h"

namespace iwm::nn {
namespace {
using detail::In;
using detail::Needs;

// The layer of node n with input x and weight w (n.i: kernel, stride).
ConvLayer LayerOf(const Node& n, const Tensor& x, const Tensor& w) {
  return ConvLayer(x.channels(), x.height(), x.width(), static_cast<int>(w.rows()),
                   static_cast<int>(n.i[0]), static_cast<int>(n.i[1]));
}

// Per worker: x chunk (NHWC), y or dy chunk (NHWC), work, dx chunk (NHWC), grad accumulator.
// n.aux[0] holds the prepared weights, n.aux[1] the input gradient's.
constexpr int kScratch = 5;

Tensor& Scratch(Node& n, int worker, int j) { return n.scratch[worker * kScratch + j]; }

void EnsureScratch(Node& n, int threads) {
  if (static_cast<int>(n.scratch.size()) < threads * kScratch) n.scratch.resize(threads * kScratch);
}

int64_t ChunkOf(const ConvLayer& l, int64_t batch) {
  return ConvChunkSamples(int64_t{l.oh()} * l.ow() * l.taps(), batch);
}

// Runs body(first_sample, count, worker) over chunks split statically over the pool.
template <class F>
void ForChunks(int64_t batch, int64_t per_chunk, F& body) {
  const int64_t chunks = (batch + per_chunk - 1) / per_chunk;
  auto task = [&](size_t i, int worker) {
    const int64_t s0 = static_cast<int64_t>(i) * per_chunk;
    body(s0, std::min(per_chunk, batch - s0), worker);
  };
  detail::ParallelTasks(static_cast<size_t>(chunks), task);
}

// Samples [s0, s0 + ns) of an image batch to channels last, into rows of dst.
void ToHwc(const Tensor& src, int c, int64_t s0, int64_t ns, Tensor& dst) {
  const int64_t hw = src.cols() / c;
  for (int64_t s = 0; s < ns; ++s) ChwToHwc(src.row(s0 + s), c, hw, dst.row(s));
}

void ConvBackward(Tape& t, Node& n) {
  const Tensor& x = In(t, n, 0);
  const Tensor& w = In(t, n, 1);
  const ConvLayer layer = LayerOf(n, x, w);
  const int64_t batch = x.rows();
  const int c = x.channels(), o = static_cast<int>(w.rows());
  const bool need_x = Needs(t, n, 0), need_w = Needs(t, n, 1);
  const bool need_b = n.inputs[2] >= 0 && Needs(t, n, 2);
  const bool relu = n.f[0] != 0.0f;
  const int threads = detail::PoolThreads();
  EnsureScratch(n, threads);
  for (int wk = 0; wk < threads; ++wk) {
    Scratch(n, wk, 4).Resize(1, layer.GradFloats());
    Scratch(n, wk, 4).SetZero();
  }
  Tensor& prep_back = n.aux[1];
  prep_back.Resize(1, std::max<int64_t>(layer.BackwardPreparedFloats(), 1));
  if (need_x) layer.PrepareBackward(w.data(), prep_back.data());
  bool first_x = false;
  Tensor* dx = need_x ? &t.GradTarget(n.inputs[0], &first_x) : nullptr;
  const int64_t per = ChunkOf(layer, batch);
  const int64_t work = std::max<int64_t>(layer.WorkFloats(static_cast<int>(per), need_x), 1);
  // With a fused ReLU, dy is masked in place (n.grad belongs to this node).
  Tensor& dy = n.grad;
  auto body = [&](int64_t s0, int64_t ns, int worker) {
    Tensor &xh = Scratch(n, worker, 0), &dyh = Scratch(n, worker, 1);
    Tensor& wb = Scratch(n, worker, 2);
    xh.Resize(per, layer.in_floats());
    dyh.Resize(per, layer.out_floats());
    wb.Resize(1, work);
    if (relu) ReluGradMask(n.value.row(s0), ns * n.value.cols(), dy.row(s0));
    ToHwc(dy, o, s0, ns, dyh);
    if (need_w || need_b) {
      ToHwc(x, c, s0, ns, xh);
      layer.AccumulateGrad(xh.data(), dyh.data(), static_cast<int>(ns), wb.data(),
                           Scratch(n, worker, 4).data());
    }
    if (need_x) {
      Tensor& dxh = Scratch(n, worker, 3);
      dxh.Resize(per, layer.in_floats());
      layer.BackwardData(n.aux[0].data(), prep_back.data(), dyh.data(), static_cast<int>(ns),
                         wb.data(), dxh.data());
      const int64_t hw = x.cols() / c;
      for (int64_t s = 0; s < ns; ++s) HwcToChw(dxh.row(s), c, hw, dx->row(s0 + s), !first_x);
    }
  };
  ForChunks(batch, per, body);
  if (!need_w && !need_b) return;
  bool first;
  Tensor* dw = need_w ? &t.GradTarget(n.inputs[1], &first) : nullptr;
  if (dw && first) dw->SetZero();
  Tensor* db = need_b ? &t.GradTarget(n.inputs[2], &first) : nullptr;
  if (db && first) db->SetZero();
  for (int wk = 0; wk < threads; ++wk)
    layer.AddGrad(Scratch(n, wk, 4).data(), dw ? dw->data() : nullptr, db ? db->data() : nullptr);
}

}  // namespace

int64_t ConvChunkSamples(int64_t patch_floats_per_sample, int64_t batch) {
  return std::clamp<int64_t>(kConvChunkFloats / std::max<int64_t>(patch_floats_per_sample, 1), 1,
                             std::max<int64_t>(batch, 1));
}

Var Conv2dOp(Var x, Var w, Var b, int kernel, int stride, bool relu) {
  Tape& t = detail::ProductTape(x, w, b, "conv2d");
  const Tensor& xv = x.value();
  const Tensor& wv = w.value();
  IWM_CHECK(xv.is_image(), "nn.conv2d: input ", xv.ShapeString(),
            " is not an image batch (expected [B, CxHxW])");
  IWM_CHECK(kernel >= 1 && stride >= 1, "nn.conv2d: kernel ", kernel, " and stride ", stride,
            " must be >= 1");
  const int c = xv.channels(), h = xv.height(), wd = xv.width(), o = static_cast<int>(wv.rows());
  const int64_t ckk = int64_t{c} * kernel * kernel;
  IWM_CHECK(wv.cols() == ckk, "nn.conv2d: weight ", wv.ShapeString(), " does not fit ", c,
            " input channels and kernel ", kernel, " (expected [O, ", ckk, "])");
  IWM_CHECK(h >= kernel && wd >= kernel, "nn.conv2d: image ", h, "x", wd,
            " is smaller than the kernel ", kernel);
  const Tensor* bv = b.valid() ? &b.value() : nullptr;
  if (bv) {
    IWM_CHECK(bv->rows() == 1 && bv->cols() == o, "nn.conv2d: bias ", bv->ShapeString(),
              " (expected [1, ", o, "])");
  }
  Node& n = t.NewNode("conv2d", ConvBackward, {x, w, b});
  n.i[0] = kernel;
  n.i[1] = stride;
  n.f[0] = relu ? 1.0f : 0.0f;
  const ConvLayer layer = LayerOf(n, xv, wv);
  const int64_t batch = xv.rows();
  n.value.ResizeImage(batch, o, layer.oh(), layer.ow());
  // The weights stay as they are until the backward (the tape's contract), so it reuses these.
  n.aux[0].Resize(1, layer.PreparedFloats());
  layer.Prepare(wv.data(), n.aux[0].data());
  const int threads = detail::PoolThreads();
  EnsureScratch(n, threads);
  const int64_t per = ChunkOf(layer, batch);
  const int64_t work = std::max<int64_t>(layer.WorkFloats(static_cast<int>(per), false), 1);
  const int64_t ohw = int64_t{layer.oh()} * layer.ow();
  auto body = [&](int64_t s0, int64_t ns, int worker) {
    Tensor &xh = Scratch(n, worker, 0), &yh = Scratch(n, worker, 1);
    Tensor& wb = Scratch(n, worker, 2);
    xh.Resize(per, layer.in_floats());
    yh.Resize(per, layer.out_floats());
    wb.Resize(1, work);
    ToHwc(xv, c, s0, ns, xh);
    layer.Forward(n.aux[0].data(), bv ? bv->data() : nullptr, relu, xh.data(), static_cast<int>(ns),
                  wb.data(), yh.data());
    for (int64_t s = 0; s < ns; ++s) HwcToChw(yh.row(s), o, ohw, n.value.row(s0 + s));
  };
  ForChunks(batch, per, body);
  return t.VarOf(n);
}

void ShiftAugment(const Tensor& in, Tensor& out, int pad, Rng& rng) {
  IWM_CHECK(in.is_image(), "nn.shift_augment: input ", in.ShapeString(),
            " is not an image batch (expected [B, CxHxW])");
  IWM_CHECK(pad >= 0, "nn.shift_augment: pad must be >= 0 (got ", pad, ")");
  IWM_CHECK(&in != &out, "nn.shift_augment: in and out must differ");
  const int c = in.channels(), h = in.height(), w = in.width();
  out.ResizeImage(in.rows(), c, h, w);
  for (int64_t s = 0; s < in.rows(); ++s) {
    const int dx = static_cast<int>(rng.Below(2 * pad + 1)) - pad;
    const int dy = static_cast<int>(rng.Below(2 * pad + 1)) - pad;
    const float* src = in.row(s);
    float* dst = out.row(s);
    for (int ch = 0; ch < c; ++ch) {
      for (int y = 0; y < h; ++y) {
        const int sy = std::clamp(y + dy, 0, h - 1);
        const float* srow = src + (int64_t{ch} * h + sy) * w;
        float* drow = dst + (int64_t{ch} * h + y) * w;
        for (int x = 0; x < w; ++x) drow[x] = srow[std::clamp(x + dx, 0, w - 1)];
      }
    }
  }
}

}  // namespace iwm::nn
