// Row ops: layer norm (with its activation fused), (grouped) softmax, log-softmax and
// SimNorm, the cross-entropies, MSE and dropout. The row math is nn/kernels.h's, the
// same kernels the world model's fused blocks call; these functions record it on the tape.
#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/rng.h"
#include "nn/kernels.h"
#include "nn/op_util.h"
#include "nn/ops.h"
#include "nn/parallel.h"

namespace iwm::nn {
namespace {
using detail::Accum;
using detail::AccumFlat;
using detail::Flat;
using detail::In;
using detail::Needs;
using detail::TapeOf;
using Seg = Eigen::Map<Eigen::ArrayXf>;
using CSeg = Eigen::Map<const Eigen::ArrayXf>;

// ---- layer norm + activation: aux[0] = xhat, aux[1] = rstd [rows, groups]; Mish layers
// keep u and e in scratch[0], scratch[1]; scratch[2] is the backward's dh ----
NormAct NormActOf(const Tape& t, const Node& n) {
  const Tensor& x = t.node(n.inputs[0]).out();
  NormAct k;
  k.rows = x.rows();
  k.cols = x.cols();
  k.group = n.i[0];
  k.act = static_cast<Act>(n.i[1]);
  k.eps = n.f[0];
  // Split over the pool only from 256k elements (a wake-up costs as much as the op below).
  k.min_rows_per_part = std::max<int64_t>(32, (int64_t{1} << 18) / std::max<int64_t>(k.cols, 1));
  if (n.inputs[1] >= 0) {
    k.gamma = t.node(n.inputs[1]).out().data();
    k.beta = t.node(n.inputs[2]).out().data();
  }
  return k;
}

void NormActBackwardOp(Tape& t, Node& n) {
  const NormAct k = NormActOf(t, n);
  const bool affine = n.inputs[1] >= 0;
  bool fg = false, fb = false;
  Tensor* dgamma = affine && Needs(t, n, 1) ? &t.GradTarget(n.inputs[1], &fg) : nullptr;
  Tensor* dbeta = affine && Needs(t, n, 2) ? &t.GradTarget(n.inputs[2], &fb) : nullptr;
  if (dgamma && fg) dgamma->SetZero();
  if (dbeta && fb) dbeta->SetZero();
  // dh is formed in place: in the input's gradient when this is its first contribution,
  // else in scratch and added.
  const bool need_x = Needs(t, n, 0);
  bool first = false;
  Tensor* dx = need_x ? &t.GradTarget(n.inputs[0], &first) : nullptr;
  Tensor& d = first ? *dx : n.scratch[2];
  d.Resize(n.grad.rows(), n.grad.cols());
  Flat(d) = Flat(n.grad);
  const bool mish = k.act == Act::kMish;
  NormActBackward(k, d.data(), n.value.data(), mish ? n.scratch[0].data() : nullptr,
                  mish ? n.scratch[1].data() : nullptr, n.aux[0].data(), n.aux[1].data(),
                  dgamma ? dgamma->data() : nullptr, dbeta ? dbeta->data() : nullptr);
  if (need_x && !first) Flat(*dx) += Flat(d);
}

// ---- softmax family: Softmax keeps its output (value), LogSoftmax the probabilities in
// aux[0] ----
void SoftmaxBackward(Tape& t, Node& n) {
  Tensor& d = n.aux[0];
  d.Resize(n.grad.rows(), n.grad.cols());
  Flat(d) = Flat(n.grad);
  SoftmaxGroupsBackward(n.value.data(), d.data(), d.size(), static_cast<int>(n.i[0]));
  AccumFlat(t, n, 0, Flat(d));
}

void LogSoftmaxBackward(Tape& t, Node& n) {
  const Tensor& p = n.aux[0];
  const Tensor& dy = n.grad;
  const int64_t g = n.i[0], cols = p.cols(), ng = cols / g;
  bool first;
  Tensor& dx = t.GradTarget(n.inputs[0], &first);
  for (int64_t r = 0; r < p.rows(); ++r) {
    for (int64_t k = 0; k < ng; ++k) {
      CSeg ps(p.row(r) + k * g, g), dys(dy.row(r) + k * g, g);
      const float s = dys.sum();
      Seg dxs(dx.row(r) + k * g, g);
      if (first) {
        dxs = dys - ps * s;
      } else {
        dxs += dys - ps * s;
      }
    }
  }
}

Var SoftmaxImpl(const char* name, Var x, int64_t group, bool log) {
  Tape& t = TapeOf(x, name);
  const Tensor& xv = x.value();
  const int64_t g = GroupSize(xv.cols(), group, name);
  Node& n = t.NewNode(name, log ? LogSoftmaxBackward : SoftmaxBackward, {x});
  n.i[0] = g;
  n.value.Resize(xv.rows(), xv.cols());
  detail::KeepImageShape(xv, n.value);
  if (!log) {
    Flat(n.value) = Flat(xv);
    SoftmaxGroups(n.value.data(), xv.size(), static_cast<int>(g));
  } else {
    n.aux[0].Resize(xv.rows(), xv.cols());
    n.aux[1].Resize(xv.rows(), xv.cols() / g);
    Flat(n.aux[0]) = Flat(xv);
    SoftmaxGroups(n.aux[0].data(), xv.size(), static_cast<int>(g), n.aux[1].data());
    for (int64_t r = 0; r < xv.rows(); ++r) {
      for (int64_t k = 0; k < xv.cols() / g; ++k) {
        Seg(n.value.row(r) + k * g, g) = CSeg(xv.row(r) + k * g, g) - n.aux[1](r, k);
      }
    }
  }
  return t.VarOf(n);
}

// ---- two-hot cross-entropy: aux[0] = softmax - twohot (the gradient of each row's loss) ----
void TwoHotCeBackward(Tape& t, Node& n) {
  if (Needs(t, n, 0)) Accum(t, n, 0, n.grad.map().col(0).asDiagonal() * n.aux[0].map());
}

void CheckTwoHot(const Tensor& logits, const TwoHotSpec& spec, const char* name) {
  IWM_CHECK(spec.num_bins >= 2 && spec.vmax > spec.vmin, "nn.", name, ": ", spec.num_bins,
            " bins on [", spec.vmin, ", ", spec.vmax,
            "] (expected at least 2 bins and vmax > vmin)");
  IWM_CHECK(logits.cols() == spec.num_bins, "nn.", name, ": logits have ", logits.cols(),
            " columns (expected ", spec.num_bins, " bins)");
}

TwoHotSpec SpecOf(const Node& n) { return TwoHotSpec{int(n.i[0]), n.f[0], n.f[1]}; }

void TwoHotDecodeBackward(Tape& t, Node& n) {
  const TwoHotSpec spec = SpecOf(n);
  const Tensor& p = n.aux[0];
  bool first;
  Tensor& dx = t.GradTarget(n.inputs[0], &first);
  for (int64_t r = 0; r < p.rows(); ++r) {
    const float y = n.aux[1](r, 0), d = n.grad(r, 0) * std::exp(std::fabs(y));
    float* g = dx.row(r);
    for (int j = 0; j < spec.num_bins; ++j) {
      const float v = d * p(r, j) * (spec.Bin(j) - y);
      g[j] = first ? v : g[j] + v;
    }
  }
}

// ---- squashed Gaussian: value [a | log sigma], aux[0] = d out ----
void SquashedGaussianBackwardOp(Tape& t, Node& n) {
  const Tensor& out = In(t, n, 0);
  const int A = int(out.cols() / 2);
  const float* y = n.value.data();
  const float* dy = n.grad.data();
  n.aux[0].Resize(out.rows(), 2 * A);
  SquashedGaussianBackward(out.data(), In(t, n, 1).data(), y, y + A, dy, dy + A, 2 * A, out.rows(),
                           A, n.f[0], n.f[1], n.aux[0].data());
  AccumFlat(t, n, 0, Flat(n.aux[0]));
}

void MseBackward(Tape& t, Node& n) {
  const Tensor& a = In(t, n, 0);
  const Tensor& b = In(t, n, 1);
  const float s = 2.0f * n.grad(0, 0) / static_cast<float>(a.size());
  for (int k = 0; k < 2; ++k) {
    if (Needs(t, n, k)) AccumFlat(t, n, k, (k == 0 ? s : -s) * (Flat(a) - Flat(b)));
  }
}

void DropoutBackward(Tape& t, Node& n) { AccumFlat(t, n, 0, Flat(n.grad) * Flat(n.aux[0])); }

}  // namespace

Var NormActOp(Var x, Var gamma, Var beta, Act act, int64_t group, float eps) {
  Tape& t = TapeOf(x, "layer_norm");
  const Tensor& xv = x.value();
  const int64_t g = GroupSize(xv.cols(), group, "layer_norm");
  IWM_CHECK(gamma.valid() == beta.valid(), "nn.layer_norm: give both gamma and beta, or neither");
  IWM_CHECK(act != Act::kTanh, "nn.layer_norm: tanh is not a fused activation (apply nn.tanh)");
  if (gamma.valid()) {
    t.CheckVar(gamma, "layer_norm");
    t.CheckVar(beta, "layer_norm");
    for (const Tensor* p : {&gamma.value(), &beta.value()}) {
      IWM_CHECK(p->rows() == 1 && p->cols() == xv.cols(), "nn.layer_norm: affine shape ",
                p->ShapeString(), " (expected [1, ", xv.cols(), "])");
    }
  }
  Node& n = t.NewNode("layer_norm", NormActBackwardOp, {x, gamma, beta});
  n.i[0] = g;
  n.i[1] = static_cast<int64_t>(act);
  n.f[0] = eps;
  if (n.scratch.size() < 3) n.scratch.resize(3);
  n.value.Resize(xv.rows(), xv.cols());
  n.aux[0].Resize(xv.rows(), xv.cols());
  n.aux[1].Resize(xv.rows(), xv.cols() / g);
  const bool mish = act == Act::kMish;
  if (mish) {
    n.scratch[0].Resize(xv.rows(), xv.cols());
    n.scratch[1].Resize(xv.rows(), xv.cols());
  }
  NormActForward(NormActOf(t, n), xv.data(), n.aux[0].data(), nullptr, nullptr, n.aux[1].data(),
                 mish ? n.scratch[0].data() : nullptr, mish ? n.scratch[1].data() : nullptr,
                 n.value.data());
  return t.VarOf(n);
}

Var LayerNormOp(Var x, Var gamma, Var beta, int64_t group, float eps) {
  return NormActOp(x, gamma, beta, Act::kNone, group, eps);
}

Var SimNorm(Var x, int64_t group) { return SoftmaxImpl("simnorm", x, group, false); }
Var Softmax(Var x, int64_t group) { return SoftmaxImpl("softmax", x, group, false); }
Var LogSoftmax(Var x, int64_t group) { return SoftmaxImpl("log_softmax", x, group, true); }

Var SoftCrossEntropy(Var logits, Var target) {
  TapeOf(logits, target, "soft_cross_entropy");
  IWM_CHECK(logits.value().SameShape(target.value()), "nn.soft_cross_entropy: target shape ",
            target.value().ShapeString(), " differs from logits (expected ",
            logits.value().ShapeString(), ")");
  // -sum_j target_j log_softmax(logits)_j; the target gets no gradient.
  return Scale(SumRows(Mul(StopGradient(target), LogSoftmax(logits))), -1.0f);
}

Var TwoHotCrossEntropy(Var logits, Var targets, const TwoHotSpec& spec) {
  Tape& t = TapeOf(logits, targets, "two_hot_cross_entropy");
  const Tensor& xv = logits.value();
  const Tensor& tv = targets.value();
  CheckTwoHot(xv, spec, "two_hot_cross_entropy");
  IWM_CHECK(tv.rows() == xv.rows() && tv.cols() == 1, "nn.two_hot_cross_entropy: targets ",
            tv.ShapeString(), " (expected [", xv.rows(), ", 1])");
  CheckFinite(tv, "nn.two_hot_cross_entropy: targets");
  Node& n = t.NewNode("two_hot_cross_entropy", TwoHotCeBackward, {logits, targets});
  n.value.Resize(xv.rows(), 1);
  n.aux[0].Resize(xv.rows(), xv.cols());
  ParallelParts(xv.rows(), 64, [&](int, int64_t r0, int64_t r1) {  // rows are independent
    for (int64_t r = r0; r < r1; ++r)
      n.value(r, 0) = SoftCE(spec, xv.row(r), tv(r, 0), 1.0f, n.aux[0].row(r));
  });
  return t.VarOf(n);
}

Var TwoHotDecode(Var logits, const TwoHotSpec& spec) {
  Tape& t = TapeOf(logits, "two_hot_decode");
  const Tensor& xv = logits.value();
  CheckTwoHot(xv, spec, "two_hot_decode");
  Node& n = t.NewNode("two_hot_decode", TwoHotDecodeBackward, {logits});
  n.i[0] = spec.num_bins;
  n.f[0] = spec.vmin;
  n.f[1] = spec.vmax;
  n.value.Resize(xv.rows(), 1);
  n.aux[0].Resize(xv.rows(), xv.cols());
  n.aux[1].Resize(xv.rows(), 1);
  DecodeRows(spec, xv.data(), int(xv.rows()), n.value.data(), n.aux[0].data(), n.aux[1].data());
  return t.VarOf(n);
}

Var SquashedGaussian(Var out, Var eps, float lo, float hi) {
  Tape& t = TapeOf(out, eps, "squashed_gaussian");
  const Tensor& ov = out.value();
  const Tensor& ev = eps.value();
  IWM_CHECK(ov.cols() % 2 == 0 && ev.rows() == ov.rows() && ev.cols() * 2 == ov.cols(),
            "nn.squashed_gaussian: output ", ov.ShapeString(), " and noise ", ev.ShapeString(),
            " (expected [B, 2A] and [B, A])");
  IWM_CHECK(hi > lo, "nn.squashed_gaussian: log sigma range [", lo, ", ", hi,
            "] (expected hi > lo)");
  const int A = int(ev.cols());
  Node& n = t.NewNode("squashed_gaussian", SquashedGaussianBackwardOp, {out, eps});
  n.f[0] = lo;
  n.f[1] = hi;
  n.value.Resize(ov.rows(), 2 * A);
  float* y = n.value.data();
  SquashedGaussianForward(ov.data(), ev.data(), ov.rows(), A, lo, hi, y, y + A, 2 * A);
  return t.VarOf(n);
}

Var Mse(Var a, Var b) {
  Tape& t = TapeOf(a, b, "mse");
  const Tensor& av = a.value();
  const Tensor& bv = b.value();
  IWM_CHECK(av.SameShape(bv), "nn.mse: shapes ", av.ShapeString(), " and ", bv.ShapeString(),
            " differ (expected equal)");
  IWM_CHECK(av.size() > 0, "nn.mse: empty inputs");
  Node& n = t.NewNode("mse", MseBackward, {a, b});
  n.value.Resize(1, 1);
  n.value(0, 0) = (Flat(av) - Flat(bv)).square().sum() / static_cast<float>(av.size());
  return t.VarOf(n);
}

Var Dropout(Var x, float p, Rng& rng) {
  Tape& t = TapeOf(x, "dropout");
  IWM_CHECK(p >= 0.0f && p < 1.0f, "nn.dropout: probability ", p,
            " out of range (expected [0, 1))");
  if (p == 0.0f) return x;
  const Tensor& xv = x.value();
  Node& n = t.NewNode("dropout", DropoutBackward, {x});
  n.value.Resize(xv.rows(), xv.cols());
  detail::KeepImageShape(xv, n.value);
  n.aux[0].Resize(xv.rows(), xv.cols());
  DropoutMask(rng, p, n.aux[0].data(), xv.size());
  Flat(n.value) = Flat(xv) * Flat(n.aux[0]);
  return t.VarOf(n);
}

}  // namespace iwm::nn
