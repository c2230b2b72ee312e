// Tape: a reverse-mode autodiff record of small ops (ggml/micrograd style). Each op in
// nn/ops.h computes its forward at once and pushes a node holding its output, what its
// backward needs, and a backward function; Tape::Backward walks the nodes in reverse.
//
// Reuse without reallocation: Reset() rewinds the tape but keeps every node and its
// buffers; the next recording reuses node i's tensors for the i-th op, so a training loop
// that records the same graph each step allocates nothing after the first step (batch
// sizes may vary below the largest seen; a block op, MlpBlockOp or ConvStackOp, keeps its
// buffers per block shape and batch size, the last four at each place, so a batch size new
// to it allocates once). Values of a rewound tape stay readable until an op overwrites them.
//
// Inference: SetGradEnabled(false) records no backward and builds no gradient buffers;
// the same layer code then runs as plain, allocation-free inference (planning).
//
// Gradients: inputs do not require grad unless asked; a parameter requires grad unless it
// is frozen (Param(p, true); a layer's Forward with Ctx::frozen). A node requires grad if any input does;
// StopGradient cuts the path. Backward adds into Parameter::grad (zero it yourself with
// ParameterSet::ZeroGrad or Adam::ZeroGrad); gradients of non-parameter nodes are readable
// with Grad() after Backward.
// Owner: the thread that records. Threading: one thread records and runs Backward; ops
// may split their inner products over the global ThreadPool (deterministic blocks).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "nn/parameter.h"
#include "nn/tensor.h"

namespace iwm {
class Rng;
}

namespace iwm::nn {

class Tape;

// A handle to one node of a tape. Cheap to copy; valid until the tape is Reset.
struct Var {
  Tape* tape = nullptr;
  int32_t id = -1;

  bool valid() const { return tape != nullptr && id >= 0; }
  const Tensor& value() const;  // the node's output
  int64_t rows() const { return value().rows(); }
  int64_t cols() const { return value().cols(); }
  bool requires_grad() const;
};

// ---- internals shared by the op implementations (nn/ops*.cpp) ----
struct Node;
using BackwardFn = void (*)(Tape& tape, Node& node);
// What an op keeps between its forward and backward beyond Tensors (a fused block's
// activations, Eigen matrices sized exactly): it lives in the node, one per (key, rows) of
// the last kMaxStates seen there (key: what fixes its shapes besides the rows), so the next
// recording's op at that place reuses it, also when two graphs alternate on one tape or the
// batch size alternates between a few values.
struct OpState {
  virtual ~OpState() = default;
  uint64_t key = 0;   // the shapes it holds (MlpBlockOp: its block's layers)
  int64_t rows = -1;  // the batch size it is sized for
};

struct Node {
  const char* op = "";                           // op name, for messages
  int32_t id = -1;                               // position on the tape
  BackwardFn backward = nullptr;                 // nullptr for leaves
  std::vector<int32_t> inputs;                   // ids of input nodes (capacity reused)
  Tensor value;                                  // output (unused if ext_value is set)
  const Tensor* ext_value = nullptr;             // output living elsewhere (a parameter's value)
  Tensor grad;                                   // d loss / d value
  Parameter* param = nullptr;                    // leaf parameter: gradient goes to param->grad
  Tensor aux[3];                                 // what the backward needs (masks, statistics, ...)
  std::vector<Tensor> scratch;                   // per-worker buffers (im2col, partial sums)
  std::vector<std::unique_ptr<OpState>> states;  // an op's own buffers (MlpBlockOp), reused
  OpState* state = nullptr;                      // the one this recording's op uses
  float f[4] = {0, 0, 0, 0};                     // op attributes
  int64_t i[4] = {0, 0, 0, 0};
  bool requires_grad = false;
  bool grad_ready = false;  // grad holds a value (else it is the first write)

  const Tensor& out() const { return ext_value ? *ext_value : value; }
};

class Tape {
 public:
  Tape();
  ~Tape();
  Tape(const Tape&) = delete;
  Tape& operator=(const Tape&) = delete;

  // Starts a new recording; keeps all buffers for reuse.
  void Reset();
  // false: inference mode (no backward, no gradient buffers). Takes effect for ops recorded
  // after the call. Default true.
  void SetGradEnabled(bool enabled) { grad_enabled_ = enabled; }
  bool grad_enabled() const { return grad_enabled_; }

  // A leaf holding a copy of t. requires_grad: Grad(var) is computed by Backward.
  Var Input(const Tensor& t, bool requires_grad = false);
  // A leaf of rows x cols to be filled through MutableValue (no copy).
  Var Input(int64_t rows, int64_t cols, bool requires_grad = false);
  Tensor& MutableValue(Var v);
  // A leaf reading p.value without copying; gradients add into p.grad unless frozen.
  Var Param(Parameter& p, bool frozen = false);

  const Tensor& Value(Var v) const;
  // d loss / d v after Backward. Throws if v got no gradient (it did not require one).
  const Tensor& Grad(Var v) const;

  // Backpropagates from a 1 x 1 loss (seed 1). Once per recording: a second call would add
  // the parameters' gradients again.
  void Backward(Var loss);
  // Backpropagates from any node with the given seed gradient (same shape as its value).
  void Backward(Var out, const Tensor& seed);

  size_t num_nodes() const { return size_; }

  // ---- for op implementers ----
  // Appends (or reuses) a node; requires_grad = grad_enabled && any input requires grad.
  Node& NewNode(const char* op, BackwardFn backward, std::initializer_list<Var> inputs);
  Node& NewNode(const char* op, BackwardFn backward, const Var* inputs, size_t n);
  Var VarOf(const Node& n) const { return Var{const_cast<Tape*>(this), n.id}; }
  Node& node(int32_t id) { return *nodes_[id]; }
  const Node& node(int32_t id) const { return *nodes_[id]; }
  // The gradient buffer of input node id for accumulation: resized and flagged; *first is
  // true when the caller must assign (=) rather than add (+=). Parameters always add.
  Tensor& GradTarget(int32_t id, bool* first);
  // The state of type S of node n for (key, rows), made if new (the oldest of more than
  // kMaxStates is dropped); sets n.state to it.
  template <class S>
  S& StateOf(Node& n, uint64_t key, int64_t rows);
  static constexpr size_t kMaxStates = 4;
  // Checks that v belongs to this tape and is current; names fname in the error.
  void CheckVar(Var v, const char* fname) const;

 private:
  void BackwardFrom(Var out, const Tensor* seed);
  void RunBackward(int32_t from);

  std::vector<std::unique_ptr<Node>> nodes_;
  size_t size_ = 0;
  bool grad_enabled_ = true;
};

template <class S>
S& Tape::StateOf(Node& n, uint64_t key, int64_t rows) {
  for (auto& st : n.states) {
    if (st->key == key && st->rows == rows) {
      if (auto* s = dynamic_cast<S*>(st.get())) return *static_cast<S*>(n.state = s);
    }
  }
  if (n.states.size() >= kMaxStates) n.states.erase(n.states.begin());
  n.states.push_back(std::make_unique<S>());
  n.states.back()->key = key;
  n.states.back()->rows = rows;
  return *static_cast<S*>(n.state = n.states.back().get());
}

}  // namespace iwm::nn
