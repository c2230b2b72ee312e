#include "nn/tape.h"

#include <cstring>

#include "core/error.h"

namespace iwm::nn {

const Tensor& Var::value() const {
  IWM_CHECK(valid(), "nn: use of an empty Var (expected the result of an op)");
  return tape->Value(*this);
}

bool Var::requires_grad() const { return valid() && tape->node(id).requires_grad; }

Tape::Tape() = default;
Tape::~Tape() = default;

void Tape::Reset() { size_ = 0; }

Node& Tape::NewNode(const char* op, BackwardFn backward, const Var* inputs, size_t n) {
  if (size_ == nodes_.size()) nodes_.push_back(std::make_unique<Node>());
  Node& node = *nodes_[size_];
  node.op = op;
  node.id = static_cast<int32_t>(size_);
  node.backward = backward;
  node.inputs.clear();
  node.ext_value = nullptr;
  node.param = nullptr;
  std::memset(node.f, 0, sizeof(node.f));
  std::memset(node.i, 0, sizeof(node.i));
  node.grad_ready = false;
  bool any = false;
  for (size_t k = 0; k < n; ++k) {
    if (!inputs[k].valid()) {
      node.inputs.push_back(-1);
      continue;
    }
    CheckVar(inputs[k], op);
    node.inputs.push_back(inputs[k].id);
    any = any || nodes_[inputs[k].id]->requires_grad;
  }
  node.requires_grad = grad_enabled_ && any && backward != nullptr;
  ++size_;
  return node;
}

Node& Tape::NewNode(const char* op, BackwardFn backward, std::initializer_list<Var> inputs) {
  return NewNode(op, backward, inputs.begin(), inputs.size());
}

void Tape::CheckVar(Var v, const char* fname) const {
  IWM_CHECK(v.tape == this, "nn.", fname, ": input belongs to another tape");
  IWM_CHECK(v.id >= 0 && static_cast<size_t>(v.id) < size_, "nn.", fname, ": stale input (node ",
            v.id, " of a tape recorded again since; expected < ", size_, ")");
}

Var Tape::Input(const Tensor& t, bool requires_grad) {
  const Var v = Input(t.rows(), t.cols(), requires_grad);
  node(v.id).value.CopyFrom(t);
  return v;
}

Var Tape::Input(int64_t rows, int64_t cols, bool requires_grad) {
  Node& n = NewNode("input", nullptr, nullptr, 0);
  n.value.Resize(rows, cols);
  n.requires_grad = grad_enabled_ && requires_grad;
  return VarOf(n);
}

Tensor& Tape::MutableValue(Var v) {
  CheckVar(v, "value");
  Node& n = node(v.id);
  IWM_CHECK(n.ext_value == nullptr, "nn.value: node ", v.id, " (", n.op,
            ") reads a parameter and cannot be written through the tape");
  return n.value;
}

Var Tape::Param(Parameter& p, bool frozen) {
  Node& n = NewNode("param", nullptr, nullptr, 0);
  n.ext_value = &p.value;
  n.param = &p;
  n.requires_grad = grad_enabled_ && !frozen;
  return VarOf(n);
}

const Tensor& Tape::Value(Var v) const {
  CheckVar(v, "value");
  return node(v.id).out();
}

const Tensor& Tape::Grad(Var v) const {
  CheckVar(v, "grad");
  const Node& n = node(v.id);
  if (n.param) return n.param->grad;
  IWM_CHECK(n.grad_ready, "nn.grad: node ", v.id, " (", n.op,
            ") has no gradient (it does not require grad, or Backward did not reach it)");
  return n.grad;
}

Tensor& Tape::GradTarget(int32_t id, bool* first) {
  Node& n = node(id);
  if (n.param) {
    *first = false;
    return n.param->grad;
  }
  if (!n.grad_ready) {
    const Tensor& v = n.out();
    n.grad.Resize(v.rows(), v.cols());
    n.grad_ready = true;
    *first = true;
  } else {
    *first = false;
  }
  return n.grad;
}

void Tape::Backward(Var loss) {
  CheckVar(loss, "backward");
  const Tensor& v = Value(loss);
  IWM_CHECK(v.rows() == 1 && v.cols() == 1, "nn.backward: loss must be 1 x 1 (got ",
            v.ShapeString(), ")");
  BackwardFrom(loss, nullptr);
}

void Tape::Backward(Var out, const Tensor& seed) {
  CheckVar(out, "backward");
  const Tensor& v = Value(out);
  IWM_CHECK(seed.SameShape(v), "nn.backward: seed gradient shape ", seed.ShapeString(),
            " differs from the output (expected ", v.ShapeString(), ")");
  BackwardFrom(out, &seed);
}

// Seeds out's gradient (1 when seed is null) and runs every backward from it.
void Tape::BackwardFrom(Var out, const Tensor* seed) {
  for (size_t k = 0; k < size_; ++k) nodes_[k]->grad_ready = false;
  if (!node(out.id).requires_grad) return;  // nothing upstream needs a gradient
  bool first;
  Tensor& g = GradTarget(out.id, &first);
  if (first) g.SetZero();
  if (seed) {
    g.map() += seed->map();
  } else {
    g(0, 0) += 1.0f;
  }
  RunBackward(out.id);
}

void Tape::RunBackward(int32_t from) {
  for (int32_t id = from; id >= 0; --id) {
    Node& n = *nodes_[id];
    if (!n.requires_grad || !n.grad_ready || n.backward == nullptr) continue;
    n.backward(*this, n);
  }
}

}  // namespace iwm::nn
