// Conv2d (no padding) as im2col + GEMM over chunks of samples, and the DrQ shift augment.
// Patch matrix of one sample: [C*k*k, P] (P = OH*OW), row c*k*k + ky*k + kx matching
// PyTorch's weight [O, C, k, k] flattened. Products run per sample in the output's [O, P]
// layout: y = W cols, dW += dy cols^T, dcols = W^T dy; no transposes are materialised.
// Chunks are split over the pool in static blocks; each worker owns its scratch (patches,
// products, partial weight gradients), and partial gradients are summed in worker order,
// so results depend on the thread count only.
#include <algorithm>
#include <cstring>

#include "core/error.h"
#include "core/rng.h"
#include "nn/op_util.h"
#include "nn/ops.h"

namespace iwm::nn {
namespace {
using detail::In;
using detail::Needs;

struct Geom {
  int c, h, w, k, s, oh, ow, o;
  int64_t p() const { return int64_t{oh} * ow; }
  int64_t ckk() const { return int64_t{c} * k * k; }
};

Geom GeomOf(const Node& n) {
  return Geom{static_cast<int>(n.i[0] >> 32), static_cast<int>(n.i[0] & 0xffffffff),
              static_cast<int>(n.i[1] >> 32), static_cast<int>(n.i[1] & 0xffffffff),
              static_cast<int>(n.i[2] >> 32), static_cast<int>(n.i[2] & 0xffffffff),
              static_cast<int>(n.i[3] >> 32), static_cast<int>(n.i[3] & 0xffffffff)};
}
void StoreGeom(Node& n, const Geom& g) {
  auto pack = [](int a, int b) { return (int64_t{a} << 32) | static_cast<uint32_t>(b); };
  n.i[0] = pack(g.c, g.h);
  n.i[1] = pack(g.w, g.k);
  n.i[2] = pack(g.s, g.oh);
  n.i[3] = pack(g.ow, g.o);
}

}  // namespace

int64_t ConvChunkSamples(int64_t patch_floats_per_sample, int64_t batch) {
  return std::clamp<int64_t>(kConvChunkFloats / std::max<int64_t>(patch_floats_per_sample, 1), 1,
                             std::max<int64_t>(batch, 1));
}

namespace {
int64_t ChunkSamples(const Geom& g, int64_t batch) {
  return ConvChunkSamples(g.p() * g.ckk(), batch);
}

// Patch matrix in the [C*k*k, P] layout: row (c, ky, kx) holds input plane c sampled at
// (oy*s + ky, ox*s + kx) for all output pixels, so each row is OH runs of OW values (long
// inner loops; stride 1 is a plain copy).
template <int S>
void Im2ColS(const Geom& g, const float* x, float* cols) {
  const int s = S > 0 ? S : g.s;
  const int64_t P = g.p();
  for (int c = 0; c < g.c; ++c) {
    for (int ky = 0; ky < g.k; ++ky) {
      for (int kx = 0; kx < g.k; ++kx) {
        float* dst = cols + ((int64_t{c} * g.k + ky) * g.k + kx) * P;
        for (int oy = 0; oy < g.oh; ++oy) {
          const float* src = x + (int64_t{c} * g.h + oy * s + ky) * g.w + kx;
          float* d = dst + int64_t{oy} * g.ow;
          for (int ox = 0; ox < g.ow; ++ox) d[ox] = src[ox * s];
        }
      }
    }
  }
}

template <int S>
void Col2ImAddS(const Geom& g, const float* cols, float* dx) {
  const int s = S > 0 ? S : g.s;
  const int64_t P = g.p();
  for (int c = 0; c < g.c; ++c) {
    for (int ky = 0; ky < g.k; ++ky) {
      for (int kx = 0; kx < g.k; ++kx) {
        const float* src = cols + ((int64_t{c} * g.k + ky) * g.k + kx) * P;
        for (int oy = 0; oy < g.oh; ++oy) {
          float* dst = dx + (int64_t{c} * g.h + oy * s + ky) * g.w + kx;
          const float* sr = src + int64_t{oy} * g.ow;
          for (int ox = 0; ox < g.ow; ++ox) dst[ox * s] += sr[ox];
        }
      }
    }
  }
}

void Im2Col(const Geom& g, const float* x, float* cols) {
  switch (g.s) {
    case 1:
      return Im2ColS<1>(g, x, cols);
    case 2:
      return Im2ColS<2>(g, x, cols);
    default:
      return Im2ColS<0>(g, x, cols);
  }
}

void Col2ImAdd(const Geom& g, const float* cols, float* dx) {
  switch (g.s) {
    case 1:
      return Col2ImAddS<1>(g, cols, dx);
    case 2:
      return Col2ImAddS<2>(g, cols, dx);
    default:
      return Col2ImAddS<0>(g, cols, dx);
  }
}

constexpr int kScratch = 5;  // per worker: patches, product, d patches, dW, db

Tensor& Scratch(Node& n, int worker, int j) { return n.scratch[worker * kScratch + j]; }

void EnsureScratch(Node& n, int threads) {
  if (static_cast<int>(n.scratch.size()) < threads * kScratch) n.scratch.resize(threads * kScratch);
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

void ConvBackward(Tape& t, Node& n) {
  const Geom g = GeomOf(n);
  const Tensor& x = In(t, n, 0);
  const Tensor& w = In(t, n, 1);
  const int64_t batch = x.rows(), P = g.p(), CKK = g.ckk();
  const bool need_x = Needs(t, n, 0), need_w = Needs(t, n, 1);
  const bool need_b = n.inputs[2] >= 0 && Needs(t, n, 2);
  const bool relu = n.f[0] != 0.0f;
  const int threads = detail::PoolThreads();
  EnsureScratch(n, threads);
  for (int wk = 0; wk < threads; ++wk) {
    if (need_w) Scratch(n, wk, 3).Resize(g.o, CKK), Scratch(n, wk, 3).SetZero();
    if (need_b) Scratch(n, wk, 4).Resize(1, g.o), Scratch(n, wk, 4).SetZero();
  }
  bool first_x = false;
  Tensor* dx = need_x ? &t.GradTarget(n.inputs[0], &first_x) : nullptr;
  // On first write each worker zeroes its own samples' rows just before scattering into
  // them (cache-hot), instead of a separate pass over the whole gradient.
  const int64_t per = ChunkSamples(g, batch);
  ConstMatMap wm(w.data(), g.o, CKK);
  // Per sample, in the output's own [O, P] layout (no transposes):
  //   dW += dY_s cols_s^T,  db += rowsum(dY_s),  dcols_s = W^T dY_s  -> col2im into dx_s.
  // With a fused ReLU, dY_s is masked in place (n.grad belongs to this node).
  Tensor& dyw = n.grad;
  auto body = [&](int64_t s0, int64_t ns, int worker) {
    Tensor& cols = Scratch(n, worker, 0);
    Tensor& dcols = Scratch(n, worker, 2);
    cols.Resize(CKK, P);
    dcols.Resize(CKK, P);
    for (int64_t s = s0; s < s0 + ns; ++s) {
      MatMap dys(dyw.row(s), g.o, P);
      if (relu) {
        ConstMatMap ys(n.value.row(s), g.o, P);
        dys = (ys.array() > 0.0f).select(dys.array(), 0.0f).matrix();
      }
      if (need_b) Scratch(n, worker, 4).map() += dys.rowwise().sum().transpose();
      if (need_w) {
        Im2Col(g, x.row(s), cols.data());
        Scratch(n, worker, 3).map().noalias() += dys * cols.map().transpose();
      }
      if (need_x) {
        dcols.map().noalias() = wm.transpose() * dys;
        if (first_x) std::memset(dx->row(s), 0, sizeof(float) * dx->cols());
        Col2ImAdd(g, dcols.data(), dx->row(s));
      }
    }
  };
  ForChunks(batch, per, body);
  if (need_w) {
    bool first;
    Tensor& dw = t.GradTarget(n.inputs[1], &first);
    if (first) dw.SetZero();
    for (int wk = 0; wk < threads; ++wk) dw.map() += Scratch(n, wk, 3).map();
  }
  if (need_b) {
    bool first;
    Tensor& db = t.GradTarget(n.inputs[2], &first);
    if (first) db.SetZero();
    for (int wk = 0; wk < threads; ++wk) db.map() += Scratch(n, wk, 4).map();
  }
}

}  // namespace

Var Conv2dOp(Var x, Var w, Var b, int kernel, int stride, bool relu) {
  IWM_CHECK(x.valid() && w.valid(), "nn.conv2d: input and weight are required");
  Tape& t = *x.tape;
  t.CheckVar(x, "conv2d");
  t.CheckVar(w, "conv2d");
  if (b.valid()) t.CheckVar(b, "conv2d");
  const Tensor& xv = x.value();
  const Tensor& wv = w.value();
  IWM_CHECK(xv.is_image(), "nn.conv2d: input ", xv.ShapeString(),
            " is not an image batch (expected [B, CxHxW])");
  IWM_CHECK(kernel >= 1 && stride >= 1, "nn.conv2d: kernel ", kernel, " and stride ", stride,
            " must be >= 1");
  Geom g{xv.channels(), xv.height(), xv.width(), kernel, stride, 0, 0, static_cast<int>(wv.rows())};
  IWM_CHECK(wv.cols() == g.ckk(), "nn.conv2d: weight ", wv.ShapeString(), " does not fit ", g.c,
            " input channels and kernel ", kernel, " (expected [O, ", g.ckk(), "])");
  IWM_CHECK(g.h >= kernel && g.w >= kernel, "nn.conv2d: image ", g.h, "x", g.w,
            " is smaller than the kernel ", kernel);
  g.oh = (g.h - kernel) / stride + 1;
  g.ow = (g.w - kernel) / stride + 1;
  const Tensor* bv = b.valid() ? &b.value() : nullptr;
  if (bv) {
    IWM_CHECK(bv->rows() == 1 && bv->cols() == g.o, "nn.conv2d: bias ", bv->ShapeString(),
              " (expected [1, ", g.o, "])");
  }
  Node& n = t.NewNode("conv2d", ConvBackward, {x, w, b});
  StoreGeom(n, g);
  n.f[0] = relu ? 1.0f : 0.0f;
  const int64_t batch = xv.rows(), P = g.p(), CKK = g.ckk();
  n.value.ResizeImage(batch, g.o, g.oh, g.ow);
  const int threads = detail::PoolThreads();
  EnsureScratch(n, threads);
  ConstMatMap wm(wv.data(), g.o, CKK);
  // Per sample: y_s [O, P] = W cols_s (+ b, ReLU), written in place.
  auto body = [&](int64_t s0, int64_t ns, int worker) {
    Tensor& cols = Scratch(n, worker, 0);
    cols.Resize(CKK, P);
    for (int64_t s = s0; s < s0 + ns; ++s) {
      Im2Col(g, xv.row(s), cols.data());
      MatMap ys(n.value.row(s), g.o, P);
      if (bv) {
        ys.colwise() = Eigen::Map<const Eigen::VectorXf>(bv->data(), g.o);
        ys.noalias() += wm * cols.map();
      } else {
        ys.noalias() = wm * cols.map();
      }
      if (relu) ys = ys.cwiseMax(0.0f);
    }
  };
  ForChunks(batch, ChunkSamples(g, batch), body);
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
