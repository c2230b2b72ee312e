// Element-wise arithmetic, activations, shape ops and reductions. Element-wise forward is
// one vectorised pass (Eigen arrays); backward one pass reading what it needs.
#include <cmath>

#include "core/error.h"
#include "nn/kernels.h"
#include "nn/op_util.h"
#include "nn/ops.h"

namespace iwm::nn {
namespace {
using detail::Accum;
using detail::AccumFlat;
using detail::In;
using detail::Needs;
using detail::TapeOf;
using Arr = Eigen::Map<Eigen::ArrayXf>;
using CArr = Eigen::Map<const Eigen::ArrayXf>;

CArr A(const Tensor& t) { return detail::Flat(t); }
Arr A(Tensor& t) { return detail::Flat(t); }

Node& UnaryNode(const char* name, BackwardFn bw, Var x) {
  Tape& t = TapeOf(x, name);
  Node& n = t.NewNode(name, bw, {x});
  const Tensor& xv = x.value();
  n.value.Resize(xv.rows(), xv.cols());
  detail::KeepImageShape(xv, n.value);
  return n;
}

// An element-wise op: f(y, x) writes the output's flat values from the input's.
template <class F>
Var Elementwise(const char* name, BackwardFn bw, Var x, F f) {
  Node& n = UnaryNode(name, bw, x);
  f(A(n.value), A(x.value()));
  return x.tape->VarOf(n);
}

// ---- binary, with b either the same shape or one row broadcast over a's rows ----
bool Broadcast(const Tensor& a, const Tensor& b, const char* name) {
  if (a.SameShape(b)) return false;
  IWM_CHECK(b.rows() == 1 && b.cols() == a.cols(), "nn.", name, ": shapes ", a.ShapeString(),
            " and ", b.ShapeString(), " differ (expected equal, or [1, ", a.cols(), "])");
  return true;
}

enum BinOp { kAdd = 0, kSub = 1, kMul = 2 };

void BinaryBackward(Tape& t, Node& n) {
  const BinOp op = static_cast<BinOp>(n.i[0]);
  const bool bc = n.i[1] != 0;
  const Tensor& a = In(t, n, 0);
  const Tensor& b = In(t, n, 1);
  const Tensor& dy = n.grad;
  const float sb = op == kSub ? -1.0f : 1.0f;  // d(a - b) / db
  if (Needs(t, n, 0)) {
    if (op != kMul) {
      AccumFlat(t, n, 0, A(dy));
    } else if (bc) {
      Accum(t, n, 0, (dy.map().array().rowwise() * b.map().row(0).array()).matrix());
    } else {
      AccumFlat(t, n, 0, A(dy) * A(b));
    }
  }
  if (!Needs(t, n, 1)) return;
  if (op == kMul && bc) {
    Accum(t, n, 1, (dy.map().array() * a.map().array()).matrix().colwise().sum());
  } else if (op == kMul) {
    AccumFlat(t, n, 1, A(dy) * A(a));
  } else if (bc) {
    Accum(t, n, 1, sb * dy.map().colwise().sum());
  } else {
    AccumFlat(t, n, 1, sb * A(dy));
  }
}

Var Binary(const char* name, BinOp op, Var a, Var b) {
  Tape& t = TapeOf(a, b, name);
  const Tensor& av = a.value();
  const Tensor& bv = b.value();
  const bool bc = Broadcast(av, bv, name);
  Node& n = t.NewNode(name, BinaryBackward, {a, b});
  n.i[0] = op;
  n.i[1] = bc;
  n.value.Resize(av.rows(), av.cols());
  detail::KeepImageShape(av, n.value);
  if (bc) {
    auto brow = bv.map().row(0).array();
    auto y = n.value.map().array();
    auto x = av.map().array();
    if (op == kAdd) y = x.rowwise() + brow;
    if (op == kSub) y = x.rowwise() - brow;
    if (op == kMul) y = x.rowwise() * brow;
  } else {
    if (op == kAdd) A(n.value) = A(av) + A(bv);
    if (op == kSub) A(n.value) = A(av) - A(bv);
    if (op == kMul) A(n.value) = A(av) * A(bv);
  }
  return t.VarOf(n);
}

// ---- unary ----
void ScaleBackward(Tape& t, Node& n) { AccumFlat(t, n, 0, A(n.grad) * n.f[0]); }
void AddScalarBackward(Tape& t, Node& n) { AccumFlat(t, n, 0, A(n.grad)); }
void SquareBackward(Tape& t, Node& n) { AccumFlat(t, n, 0, 2.0f * A(n.grad) * A(In(t, n, 0))); }
void ReluBackward(Tape& t, Node& n) {
  AccumFlat(t, n, 0, (A(In(t, n, 0)) > 0.0f).select(A(n.grad), 0.0f));
}
void TanhBackward(Tape& t, Node& n) {
  AccumFlat(t, n, 0, A(n.grad) * (1.0f - A(n.value).square()));
}
void SigmoidBackward(Tape& t, Node& n) {
  AccumFlat(t, n, 0, A(n.grad) * A(n.value) * (1.0f - A(n.value)));
}
void ExpBackward(Tape& t, Node& n) { AccumFlat(t, n, 0, A(n.grad) * A(n.value)); }
void LogBackward(Tape& t, Node& n) { AccumFlat(t, n, 0, A(n.grad) / A(In(t, n, 0))); }
void SoftplusBackward(Tape& t, Node& n) {
  const CArr x = A(In(t, n, 0));
  AccumFlat(t, n, 0, A(n.grad) * x.logistic());
}

// Mish: aux[0] = e = exp(min(x, 20)) (nn/kernels.h MishForward / MishBackwardMul).
void MishBackward(Tape& t, Node& n) {
  Tensor& d = n.aux[1];
  d.Resize(n.grad.rows(), n.grad.cols());
  A(d) = A(n.grad);
  MishBackwardMul(In(t, n, 0).data(), n.aux[0].data(), d.data(), d.size());
  AccumFlat(t, n, 0, A(d));
}

// ---- shape: joins and slices along the batch axis (rows) or the feature axis (cols) ----
// The part [at, at + len) of t along that axis.
template <class T>
auto Along(T& t, bool rows, int64_t at, int64_t len) {
  return rows ? t.map().block(at, 0, len, t.cols()) : t.map().block(0, at, t.rows(), len);
}

void JoinBackward(Tape& t, Node& n) {  // i[2]: 1 rows, 0 columns
  const bool rows = n.i[2] != 0;
  int64_t at = 0;
  for (size_t k = 0; k < n.inputs.size(); ++k) {
    const Tensor& v = t.node(n.inputs[k]).out();
    const int64_t len = rows ? v.rows() : v.cols();
    if (Needs(t, n, static_cast<int>(k)))
      Accum(t, n, static_cast<int>(k), Along(n.grad, rows, at, len));
    at += len;
  }
}

void SliceBackward(Tape& t, Node& n) {  // i[0] begin, i[1] count, i[2] rows
  bool first;
  Tensor& g = t.GradTarget(n.inputs[0], &first);
  if (first) g.SetZero();
  Along(g, n.i[2] != 0, n.i[0], n.i[1]) += n.grad.map();
}

Var Join(const char* name, const Var* parts, size_t count, bool rows) {
  IWM_CHECK(count >= 1, "nn.", name, ": no inputs (expected at least one)");
  Tape& t = TapeOf(parts[0], name);
  const int64_t fixed = rows ? parts[0].value().cols() : parts[0].value().rows();
  int64_t total = 0;
  for (size_t k = 0; k < count; ++k) {
    TapeOf(parts[k], name);
    IWM_CHECK(parts[k].tape == &t, "nn.", name, ": inputs belong to different tapes");
    const Tensor& v = parts[k].value();
    IWM_CHECK((rows ? v.cols() : v.rows()) == fixed, "nn.", name, ": input ", k + 1, " has ",
              rows ? v.cols() : v.rows(), rows ? " columns" : " rows", " (expected ", fixed, ")");
    total += rows ? v.rows() : v.cols();
  }
  Node& n = t.NewNode(name, JoinBackward, parts, count);
  n.i[2] = rows;
  n.value.Resize(rows ? total : fixed, rows ? fixed : total);
  int64_t at = 0;
  for (size_t k = 0; k < count; ++k) {
    const Tensor& v = parts[k].value();
    const int64_t len = rows ? v.rows() : v.cols();
    Along(n.value, rows, at, len) = v.map();
    at += len;
  }
  return t.VarOf(n);
}

Var Slice(const char* name, Var x, int64_t begin, int64_t count, bool rows) {
  Tape& t = TapeOf(x, name);
  const Tensor& xv = x.value();
  const int64_t size = rows ? xv.rows() : xv.cols();
  IWM_CHECK(begin >= 0 && count >= 0 && begin + count <= size, "nn.", name, ": ",
            rows ? "rows [" : "columns [", begin, ", ", begin + count,
            ") out of range (expected within [0, ", size, "])");
  Node& n = t.NewNode(name, SliceBackward, {x});
  n.i[0] = begin;
  n.i[1] = count;
  n.i[2] = rows;
  n.value.Resize(rows ? count : xv.rows(), rows ? xv.cols() : count);
  n.value.map() = Along(xv, rows, begin, count);
  return t.VarOf(n);
}

void ReshapeBackward(Tape& t, Node& n) { AccumFlat(t, n, 0, A(n.grad)); }

// ---- reductions ----
// Sum and mean over everything (i[0] = 0) or over each row (i[0] = 1), times f[0]: every
// input element's gradient is its output's gradient times f[0].
void ReduceBackward(Tape& t, Node& n) {
  bool first;
  Tensor& dx = t.GradTarget(n.inputs[0], &first);
  for (int64_t r = 0; r < dx.rows(); ++r) {
    Arr row(dx.row(r), dx.cols());
    const float g = n.grad(n.i[0] ? r : 0, 0) * n.f[0];
    if (first) {
      row.setConstant(g);
    } else {
      row += g;
    }
  }
}

Var Reduce(const char* name, Var x, bool rows, bool mean) {
  Tape& t = TapeOf(x, name);
  const Tensor& xv = x.value();
  const int64_t count = rows ? xv.cols() : xv.size();
  IWM_CHECK(!mean || count > 0, "nn.", name, ": empty input (got ", xv.ShapeString(), ")");
  Node& n = t.NewNode(name, ReduceBackward, {x});
  n.i[0] = rows;
  n.f[0] = mean ? 1.0f / static_cast<float>(count) : 1.0f;
  n.value.Resize(rows ? xv.rows() : 1, 1);
  if (rows) {
    n.value.map() = xv.map().rowwise().sum() * n.f[0];
  } else {
    n.value(0, 0) = A(xv).sum() * n.f[0];
  }
  return t.VarOf(n);
}

}  // namespace

namespace detail {
int64_t LeadingConstantColumns(const Tape& t, const Node& n) {
  if (n.backward != JoinBackward || n.i[2] != 0) return 0;  // a column concat only
  int64_t cols = 0;
  for (int32_t id : n.inputs) {
    if (t.node(id).requires_grad) break;
    cols += t.node(id).out().cols();
  }
  return cols;
}
}  // namespace detail

Var Add(Var a, Var b) { return Binary("add", kAdd, a, b); }
Var Sub(Var a, Var b) { return Binary("sub", kSub, a, b); }
Var Mul(Var a, Var b) { return Binary("mul", kMul, a, b); }

Var Scale(Var x, float s) {
  Node& n = UnaryNode("scale", ScaleBackward, x);
  n.f[0] = s;
  A(n.value) = A(x.value()) * s;
  return x.tape->VarOf(n);
}

Var AddScalar(Var x, float s) {
  return Elementwise("add_scalar", AddScalarBackward, x, [s](Arr y, CArr a) { y = a + s; });
}

Var Square(Var x) {
  return Elementwise("square", SquareBackward, x, [](Arr y, CArr a) { y = a.square(); });
}

Var Relu(Var x) {
  return Elementwise("relu", ReluBackward, x, [](Arr y, CArr a) { y = a.max(0.0f); });
}

Var Tanh(Var x) {
  return Elementwise("tanh", TanhBackward, x, [](Arr y, CArr a) { y = a.tanh(); });
}

Var Sigmoid(Var x) {
  return Elementwise("sigmoid", SigmoidBackward, x, [](Arr y, CArr a) { y = a.logistic(); });
}

Var Exp(Var x) {
  return Elementwise("exp", ExpBackward, x, [](Arr y, CArr a) { y = a.exp(); });
}

Var Log(Var x) {
  return Elementwise("log", LogBackward, x, [](Arr y, CArr a) { y = a.log(); });
}

Var Softplus(Var x) {
  return Elementwise("softplus", SoftplusBackward, x,
                     [](Arr y, CArr a) { y = (a > 20.0f).select(a, a.min(20.0f).exp().log1p()); });
}

Var Mish(Var x) {
  Node& n = UnaryNode("mish", MishBackward, x);
  n.aux[0].Resize(x.value().rows(), x.value().cols());
  MishForward(x.value().data(), n.aux[0].data(), n.value.data(), n.value.size());
  return x.tape->VarOf(n);
}

Var Concat(const Var* parts, size_t count) { return Join("concat", parts, count, false); }

Var Concat(std::initializer_list<Var> parts) { return Concat(parts.begin(), parts.size()); }

Var SliceCols(Var x, int64_t begin, int64_t count) {
  return Slice("slice_cols", x, begin, count, false);
}

Var StackRows(const Var* parts, size_t count) { return Join("stack_rows", parts, count, true); }

Var SliceRows(Var x, int64_t begin, int64_t count) {
  return Slice("slice_rows", x, begin, count, true);
}

void Split(Var x, std::initializer_list<int64_t> sizes, Var* out) {
  TapeOf(x, "split");
  int64_t total = 0;
  for (int64_t w : sizes) {
    IWM_CHECK(w >= 0, "nn.split: negative width ", w);
    total += w;
  }
  IWM_CHECK(total == x.cols(), "nn.split: widths sum to ", total, " (expected ", x.cols(),
            " columns)");
  int64_t c0 = 0, k = 0;
  for (int64_t w : sizes) {
    out[k++] = SliceCols(x, c0, w);
    c0 += w;
  }
}

Var Reshape(Var x, int64_t rows, int64_t cols) {
  Tape& t = TapeOf(x, "reshape");
  const Tensor& xv = x.value();
  IWM_CHECK(rows >= 0 && cols >= 0 && rows * cols == xv.size(), "nn.reshape: ", xv.ShapeString(),
            " cannot be viewed as [", rows, ", ", cols, "] (expected ", xv.size(), " elements)");
  Node& n = t.NewNode("reshape", ReshapeBackward, {x});
  n.value.Resize(rows, cols);
  A(n.value) = A(xv);
  return t.VarOf(n);
}

Var StopGradient(Var x) {
  Tape& t = TapeOf(x, "stop_gradient");
  Node& n = t.NewNode("stop_gradient", nullptr, {x});
  n.ext_value = &x.value();  // an alias: no copy
  n.requires_grad = false;
  return t.VarOf(n);
}

Var Sum(Var x) { return Reduce("sum", x, false, false); }
Var Mean(Var x) { return Reduce("mean", x, false, true); }
Var SumRows(Var x) { return Reduce("sum_rows", x, true, false); }
Var MeanRows(Var x) { return Reduce("mean_rows", x, true, true); }

void CheckFinite(const Tensor& t, const char* what) {
  const float* p = t.data();
  for (int64_t i = 0, n = t.size(); i < n; ++i) {
    if (!std::isfinite(p[i])) {
      Fail(what, ": non-finite value ", p[i], " at row ", i / t.cols() + 1, ", col ",
           i % t.cols() + 1, " of a ", t.ShapeString(), " tensor (expected finite numbers)");
    }
  }
}

}  // namespace iwm::nn
