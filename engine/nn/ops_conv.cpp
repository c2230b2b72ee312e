// Conv2d (no padding) on ConvLayer (conv_layer.h), and the DrQ shift augment.
// The op's images are [B, C*H*W] in PyTorch's (C, H, W) order; each chunk of samples is
// transposed to channels last at the boundary (input forward; output gradient and, for the
// weight gradient, the input again in the backward) and back (output, input gradient), so
// the op runs the same kernels as the world model's encoder, direct or Winograd when its
// shapes allow. Chunks are split over the pool in static parts (ParallelParts, as the encoder's
// ConvStack); each part owns its scratch (NHWC chunks, work, a gradient accumulator), and
// accumulators are summed in part order, so results depend on the thread count only.
#include <algorithm>
#include <cstring>
#include <vector>

#include "core/error.h"
#include "core/rng.h"
#include "nn/conv_layer.h"
#include "nn/op_util.h"
#include "nn/ops.h"
#include "nn/parallel.h"

namespace iwm::nn {
namespace {
using detail::In;
using detail::Needs;

// The layer of node n with input x and weight w (n.i: kernel, stride).
ConvLayer LayerOf(const Node& n, const Tensor& x, const Tensor& w) {
  return ConvLayer(x.channels(), x.height(), x.width(), static_cast<int>(w.rows()),
                   static_cast<int>(n.i[0]), static_cast<int>(n.i[1]));
}

// Per part: x chunk (NHWC), y or dy chunk (NHWC), work, dx chunk (NHWC), grad accumulator.
// n.aux[0] holds the prepared weights, n.aux[1] the input gradient's.
constexpr int kScratch = 5;

Tensor& Scratch(Node& n, int part, int j) { return n.scratch[part * kScratch + j]; }

// The chunks of node n's batch (about kConvChunkFloats of patches each) and the parts they
// are split over (ParallelParts, static); sizes n's scratch for them.
struct Chunks {
  int64_t batch, per, count;
  int parts;
};
Chunks ChunksOf(Node& n, const ConvLayer& l, int64_t batch) {
  Chunks c{batch, ConvChunkSamples(int64_t{l.oh()} * l.ow() * l.taps(), batch), 0, 1};
  c.count = (batch + c.per - 1) / c.per;
  c.parts = PartsFor(c.count, 1);
  if (static_cast<int>(n.scratch.size()) < c.parts * kScratch) n.scratch.resize(c.parts * kScratch);
  return c;
}

// Runs body(first_sample, count, part) over the chunks.
template <class F>
void ForChunks(const Chunks& c, F&& body) {
  ParallelParts(c.count, 1, [&](int part, int64_t k0, int64_t k1) {
    for (int64_t k = k0; k < k1; ++k) body(k * c.per, std::min(c.per, c.batch - k * c.per), part);
  });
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
  const Chunks ch = ChunksOf(n, layer, batch);
  for (int p = 0; p < ch.parts; ++p) {
    Scratch(n, p, 4).Resize(1, layer.GradFloats());
    Scratch(n, p, 4).SetZero();
  }
  Tensor& prep_back = n.aux[1];
  prep_back.Resize(1, std::max<int64_t>(layer.BackwardPreparedFloats(), 1));
  if (need_x) layer.PrepareBackward(w.data(), prep_back.data());
  bool first_x = false;
  Tensor* dx = need_x ? &t.GradTarget(n.inputs[0], &first_x) : nullptr;
  const int64_t per = ch.per;
  const int64_t work = std::max<int64_t>(layer.WorkFloats(static_cast<int>(per), need_x), 1);
  // With a fused ReLU, dy is masked in place (n.grad belongs to this node).
  Tensor& dy = n.grad;
  auto body = [&](int64_t s0, int64_t ns, int part) {
    Tensor &xh = Scratch(n, part, 0), &dyh = Scratch(n, part, 1);
    Tensor& wb = Scratch(n, part, 2);
    xh.Resize(per, layer.in_floats());
    dyh.Resize(per, layer.out_floats());
    wb.Resize(1, work);
    if (relu) ReluGradMask(n.value.row(s0), ns * n.value.cols(), dy.row(s0));
    ToHwc(dy, o, s0, ns, dyh);
    if (need_w || need_b) {
      ToHwc(x, c, s0, ns, xh);
      layer.AccumulateGrad(xh.data(), dyh.data(), static_cast<int>(ns), wb.data(),
                           Scratch(n, part, 4).data());
    }
    if (need_x) {
      Tensor& dxh = Scratch(n, part, 3);
      dxh.Resize(per, layer.in_floats());
      layer.BackwardData(n.aux[0].data(), prep_back.data(), dyh.data(), static_cast<int>(ns),
                         wb.data(), dxh.data());
      const int64_t hw = x.cols() / c;
      for (int64_t s = 0; s < ns; ++s) HwcToChw(dxh.row(s), c, hw, dx->row(s0 + s), !first_x);
    }
  };
  ForChunks(ch, body);
  if (!need_w && !need_b) return;
  bool first;
  Tensor* dw = need_w ? &t.GradTarget(n.inputs[1], &first) : nullptr;
  if (dw && first) dw->SetZero();
  Tensor* db = need_b ? &t.GradTarget(n.inputs[2], &first) : nullptr;
  if (db && first) db->SetZero();
  for (int p = 0; p < ch.parts; ++p)
    layer.AddGrad(Scratch(n, p, 4).data(), dw ? dw->data() : nullptr, db ? db->data() : nullptr);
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
  const Chunks ch = ChunksOf(n, layer, batch);
  const int64_t per = ch.per;
  const int64_t work = std::max<int64_t>(layer.WorkFloats(static_cast<int>(per), false), 1);
  const int64_t ohw = int64_t{layer.oh()} * layer.ow();
  auto body = [&](int64_t s0, int64_t ns, int part) {
    Tensor &xh = Scratch(n, part, 0), &yh = Scratch(n, part, 1);
    Tensor& wb = Scratch(n, part, 2);
    xh.Resize(per, layer.in_floats());
    yh.Resize(per, layer.out_floats());
    wb.Resize(1, work);
    ToHwc(xv, c, s0, ns, xh);
    layer.Forward(n.aux[0].data(), bv ? bv->data() : nullptr, relu, xh.data(), static_cast<int>(ns),
                  wb.data(), yh.data());
    for (int64_t s = 0; s < ns; ++s) HwcToChw(yh.row(s), o, ohw, n.value.row(s0 + s));
  };
  ForChunks(ch, body);
  return t.VarOf(n);
}

void ShiftAugment(const Tensor& in, Tensor& out, int pad, Rng& rng) {
  IWM_CHECK(in.is_image(), "nn.shift_augment: input ", in.ShapeString(),
            " is not an image batch (expected [B, CxHxW])");
  IWM_CHECK(pad >= 0, "nn.shift_augment: pad must be >= 0 (got ", pad, ")");
  IWM_CHECK(&in != &out, "nn.shift_augment: in and out must differ");
  out.ResizeImage(in.rows(), in.channels(), in.height(), in.width());
  thread_local std::vector<int32_t> shift;  // sized once per batch size: no allocation after
  shift.resize(size_t(2 * in.rows()));
  for (int32_t& s : shift) s = static_cast<int32_t>(rng.Below(2 * pad + 1));
  ShiftImages(in.data(), in.rows(), in.channels(), in.height(), in.width(), shift.data(), pad,
              out.data());
}

void ShiftImages(const float* src, int64_t n, int c, int h, int w, const int32_t* shift, int pad,
                 float* dst) {
  const int64_t hw = int64_t{h} * w;
  // A shifted row is the clamped edge value, a contiguous run of the source row, and the
  // other edge value.
  ParallelParts(n, 16, [&](int, int64_t i0, int64_t i1) {
    for (int64_t i = i0; i < i1; ++i) {
      const float* in = src + i * c * hw;
      float* out = dst + i * c * hw;
      if (!shift) {
        std::copy(in, in + c * hw, out);
        continue;
      }
      const int dx = shift[2 * i] - pad, sy = shift[2 * i + 1];
      const int x0 = std::clamp(-dx, 0, w), x1 = std::clamp(w - dx, x0, w);  // [x0, x1): inside
      for (int64_t y = 0; y < int64_t{c} * h; ++y) {  // row y % h of channel y / h
        const int64_t ch = y / h;
        const float* row = in + ch * hw + std::clamp(int(y % h) + sy - pad, 0, h - 1) * int64_t{w};
        float* o = out + y * w;
        std::fill(o, o + x0, row[0]);
        std::copy(row + x0 + dx, row + x1 + dx, o + x0);
        std::fill(o + x1, o + w, row[w - 1]);
      }
    }
  });
}

}  // namespace iwm::nn
