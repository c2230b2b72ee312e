// The linear op on the register-blocked GEMM (nn/gemm.h).
#include "core/error.h"
#include "nn/op_util.h"
#include "nn/ops.h"
#include "nn/parallel.h"

namespace iwm::nn {
namespace {
using detail::In;
using detail::Needs;

// y = x W^T (+ b). The products are nn::Gemm through nn/parallel.h's MatMul* (the world
// model's MlpBlock makes the same calls); the bias is added after the product, as MlpBlock
// adds it.
void Backward(Tape& t, Node& n) {
  const Tensor& x = In(t, n, 0);
  const Tensor& w = In(t, n, 1);
  const Tensor& dy = n.grad;
  const int batch = int(x.rows()), in = int(w.cols()), out = int(w.rows());
  if (Needs(t, n, 0)) {  // dx (+)= dy W
    bool first;
    Tensor& dx = t.GradTarget(n.inputs[0], &first);
    MatMulAB(batch, in, out, dy.data(), out, w.data(), in, first ? 0.0f : 1.0f, dx.data(), in);
  }
  if (Needs(t, n, 1)) {  // dW (+)= dy^T x
    bool first;
    Tensor& dw = t.GradTarget(n.inputs[1], &first);
    MatMulAtB(out, in, batch, dy.data(), out, x.data(), in, first ? 0.0f : 1.0f, dw.data(), in);
  }
  if (n.inputs[2] >= 0 && Needs(t, n, 2)) detail::Accum(t, n, 2, dy.map().colwise().sum());
}
}  // namespace

Var LinearOp(Var x, Var w, Var b) {
  Tape& t = detail::ProductTape(x, w, b, "linear");
  const Tensor& xv = x.value();
  const Tensor& wv = w.value();
  IWM_CHECK(xv.cols() == wv.cols(), "nn.linear: input has ", xv.cols(), " features (expected ",
            wv.cols(), ")");
  if (b.valid()) {
    IWM_CHECK(b.value().rows() == 1 && b.value().cols() == wv.rows(), "nn.linear: bias shape ",
              b.value().ShapeString(), " (expected [1, ", wv.rows(), "])");
  }
  Node& n = t.NewNode("linear", Backward, {x, w, b});
  const int batch = int(xv.rows()), in = int(wv.cols()), out = int(wv.rows());
  n.value.Resize(batch, out);
  MatMulABt(batch, out, in, xv.data(), in, wv.data(), in, 0.0f, n.value.data(), out);
  if (b.valid()) {
    n.value.map().rowwise() +=
        Eigen::Map<const Eigen::RowVectorXf>(b.value().data(), b.value().cols());
  }
  return t.VarOf(n);
}

}  // namespace iwm::nn
