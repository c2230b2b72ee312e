// Linear and grouped (block-diagonal) linear ops: products split over the pool by rows.
#include "core/error.h"
#include "nn/op_util.h"
#include "nn/ops.h"

namespace iwm::nn {
namespace {
using detail::In;
using detail::Needs;

void CheckLinearShapes(const char* name, const Tensor& x, const Tensor& w, const Tensor* b,
                       int64_t groups) {
  IWM_CHECK(x.cols() == groups * w.cols(), "nn.", name, ": input has ", x.cols(),
            " features (expected ", groups * w.cols(), " = weight in-features x ", groups, ")");
  IWM_CHECK(w.rows() % groups == 0, "nn.", name, ": weight rows ", w.rows(), " do not split into ",
            groups, " groups");
  if (b) {
    IWM_CHECK(b->rows() == 1 && b->cols() == w.rows(), "nn.", name, ": bias shape ",
              b->ShapeString(), " (expected [1, ", w.rows(), "])");
  }
}

// y_k = x_k W_k^T + b_k for k in [0, groups); groups = 1 is the plain linear.
void Forward(const Tensor& x, const Tensor& w, const Tensor* b, int64_t groups, Tensor& y) {
  const int64_t batch = x.rows(), in = w.cols(), out = w.rows() / groups;
  y.Resize(batch, w.rows());
  auto body = [&](int64_t k, int64_t r0, int64_t r1) {
    const int64_t n = r1 - r0;
    if (n <= 0) return;
    ConstStridedMap xk(x.data() + r0 * x.cols() + k * in, n, in, Stride(x.cols()));
    StridedMap yk(y.data() + r0 * y.cols() + k * out, n, out, Stride(y.cols()));
    ConstMatMap wk(w.data() + k * out * in, out, in);
    if (b) {
      yk.rowwise() = Eigen::Map<const Eigen::RowVectorXf>(b->data() + k * out, out);
      yk.noalias() += xk * wk.transpose();
    } else {
      yk.noalias() = xk * wk.transpose();
    }
  };
  detail::SplitRows(groups, batch, double(batch) * in * out, body);
}

void Backward(Tape& t, Node& n) {
  const int64_t groups = n.i[0];
  const Tensor& x = In(t, n, 0);
  const Tensor& w = In(t, n, 1);
  const Tensor& dy = n.grad;
  const int64_t batch = x.rows(), in = w.cols(), out = w.rows() / groups;
  if (Needs(t, n, 0)) {
    bool first;
    Tensor& dx = t.GradTarget(n.inputs[0], &first);
    auto body = [&](int64_t k, int64_t r0, int64_t r1) {
      const int64_t m = r1 - r0;
      if (m <= 0) return;
      ConstStridedMap dyk(dy.data() + r0 * dy.cols() + k * out, m, out, Stride(dy.cols()));
      StridedMap dxk(dx.data() + r0 * dx.cols() + k * in, m, in, Stride(dx.cols()));
      ConstMatMap wk(w.data() + k * out * in, out, in);
      if (first) {
        dxk.noalias() = dyk * wk;
      } else {
        dxk.noalias() += dyk * wk;
      }
    };
    detail::SplitRows(groups, batch, double(batch) * in * out, body);
  }
  if (Needs(t, n, 1)) {
    bool first;
    Tensor& dw = t.GradTarget(n.inputs[1], &first);
    // dW_k rows [r0, r1) = dy_k[:, r0:r1]^T x_k.
    auto body = [&](int64_t k, int64_t r0, int64_t r1) {
      const int64_t m = r1 - r0;
      if (m <= 0) return;
      ConstStridedMap dyk(dy.data() + k * out + r0, batch, m, Stride(dy.cols()));
      ConstStridedMap xk(x.data() + k * in, batch, in, Stride(x.cols()));
      MatMap dwk(dw.data() + (k * out + r0) * in, m, in);
      if (first) {
        dwk.noalias() = dyk.transpose() * xk;
      } else {
        dwk.noalias() += dyk.transpose() * xk;
      }
    };
    detail::SplitRows(groups, out, double(batch) * in * out, body);
  }
  if (n.inputs[2] >= 0 && Needs(t, n, 2)) {
    detail::Accum(t, n, 2, dy.map().colwise().sum());
  }
}

Var LinearImpl(const char* name, Var x, Var w, Var b, int64_t groups) {
  IWM_CHECK(x.valid() && w.valid(), "nn.", name, ": input and weight are required");
  Tape& t = *x.tape;
  t.CheckVar(x, name);
  t.CheckVar(w, name);
  if (b.valid()) t.CheckVar(b, name);
  const Tensor& xv = x.value();
  const Tensor& wv = w.value();
  const Tensor* bv = b.valid() ? &b.value() : nullptr;
  IWM_CHECK(groups >= 1, "nn.", name, ": groups must be >= 1 (got ", groups, ")");
  CheckLinearShapes(name, xv, wv, bv, groups);
  Node& n = t.NewNode(name, Backward, {x, w, b});
  n.i[0] = groups;
  Forward(xv, wv, bv, groups, n.value);
  return t.VarOf(n);
}

}  // namespace

Var LinearOp(Var x, Var w, Var b) { return LinearImpl("linear", x, w, b, 1); }

Var GroupedLinear(Var x, Var w, Var b, int64_t groups) {
  return LinearImpl("grouped_linear", x, w, b, groups);
}

}  // namespace iwm::nn
