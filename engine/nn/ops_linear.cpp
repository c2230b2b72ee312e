// Linear and grouped (block-diagonal) linear ops on the register-blocked GEMM (nn/gemm.h).
#include "core/error.h"
#include "nn/op_util.h"
#include "nn/ops.h"
#include "nn/parallel.h"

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

// y_k = x_k W_k^T + b_k for k in [0, groups); groups = 1 is the plain linear. The products are
// nn::Gemm through nn/parallel.h's MatMul* (the world model's MlpBlock makes the same calls),
// the bias is added after the product, as MlpBlock adds it.
void Forward(const Tensor& x, const Tensor& w, const Tensor* b, int64_t groups, Tensor& y) {
  const int batch = int(x.rows()), in = int(w.cols()), out = int(w.rows() / groups);
  y.Resize(batch, w.rows());
  for (int64_t k = 0; k < groups; ++k) {
    MatMulABt(batch, out, in, x.data() + k * in, int(x.cols()), w.data() + k * out * in, in, 0.0f,
              y.data() + k * out, int(y.cols()));
  }
  if (b) y.map().rowwise() += Eigen::Map<const Eigen::RowVectorXf>(b->data(), b->cols());
}

void Backward(Tape& t, Node& n) {
  const int64_t groups = n.i[0];
  const Tensor& x = In(t, n, 0);
  const Tensor& w = In(t, n, 1);
  const Tensor& dy = n.grad;
  const int batch = int(x.rows()), in = int(w.cols()), out = int(w.rows() / groups);
  if (Needs(t, n, 0)) {
    bool first;
    Tensor& dx = t.GradTarget(n.inputs[0], &first);
    for (int64_t k = 0; k < groups; ++k) {  // dx_k (+)= dy_k W_k
      MatMulAB(batch, in, out, dy.data() + k * out, int(dy.cols()), w.data() + k * out * in, in,
               first ? 0.0f : 1.0f, dx.data() + k * in, int(dx.cols()));
    }
  }
  if (Needs(t, n, 1)) {
    bool first;
    Tensor& dw = t.GradTarget(n.inputs[1], &first);
    for (int64_t k = 0; k < groups; ++k) {  // dW_k (+)= dy_k^T x_k
      MatMulAtB(out, in, batch, dy.data() + k * out, int(dy.cols()), x.data() + k * in,
                int(x.cols()), first ? 0.0f : 1.0f, dw.data() + k * out * in, in);
    }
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
