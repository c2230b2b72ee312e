// Internal helpers of the op implementations (not part of the public API): input access,
// gradient accumulation, shape checks.
// Owner: nn. Threading: called from the recording thread only.
#pragma once

#include <algorithm>
#include <cstdint>

#include "core/error.h"
#include "nn/tape.h"

namespace iwm::nn::detail {

inline const Tensor& In(Tape& t, const Node& n, int k) { return t.node(n.inputs[k]).out(); }
inline bool Needs(Tape& t, const Node& n, int k) {
  return n.inputs[k] >= 0 && t.node(n.inputs[k]).requires_grad;
}

// g(input k) = expr on first write, += expr after. expr has the input's shape (as a matrix).
template <class Expr>
void Accum(Tape& t, const Node& n, int k, const Expr& e) {
  bool first;
  Tensor& g = t.GradTarget(n.inputs[k], &first);
  if (first) {
    g.map().noalias() = e;
  } else {
    g.map().noalias() += e;
  }
}

// A tensor's values as one flat array.
inline Eigen::Map<const Eigen::ArrayXf> Flat(const Tensor& t) { return {t.data(), t.size()}; }
inline Eigen::Map<Eigen::ArrayXf> Flat(Tensor& t) { return {t.data(), t.size()}; }

// g(input k) = e on first write, += e after; e is a flat array of the input's size.
template <class Expr>
void AccumFlat(Tape& t, const Node& n, int k, const Expr& e) {
  bool first;
  Tensor& g = t.GradTarget(n.inputs[k], &first);
  if (first) {
    Flat(g) = e;
  } else {
    Flat(g) += e;
  }
}

// The tape of x, checked to be a current node of it; name is the op's, for messages.
inline Tape& TapeOf(Var x, const char* name) {
  IWM_CHECK(x.valid(), "nn.", name, ": input is an empty Var (expected the result of an op)");
  x.tape->CheckVar(x, name);
  return *x.tape;
}
// The one tape of a and b.
inline Tape& TapeOf(Var a, Var b, const char* name) {
  Tape& t = TapeOf(a, name);
  IWM_CHECK(&TapeOf(b, name) == &t, "nn.", name, ": inputs belong to another tape");
  return t;
}

// The leading columns of node n that no gradient flows on from: when n is a column Concat,
// the columns of its parts before the first part that needs a gradient; else 0. An op
// reading n may skip forming its gradient there (MlpBlockOp on the policy step's [sg[z], a]).
int64_t LeadingConstantColumns(const Tape& t, const Node& n);

// Copies the image shape of src onto dst when src is an image batch of the same width.
inline void KeepImageShape(const Tensor& src, Tensor& dst) {
  if (src.is_image() && src.cols() == dst.cols()) {
    dst.SetImageShape(src.channels(), src.height(), src.width());
  }
}

}  // namespace iwm::nn::detail
