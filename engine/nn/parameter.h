// Parameter and ParameterSet: the learnable tensors of a network and named views of them.
// A Parameter holds its value and its gradient (same 2-D layout), either its own or views
// into a ParamStore's flat buffers (nn/block.h: the store's Parameter(i)), and carries its PyTorch
// shape for checkpoints: a linear weight is [out, in] stored as out x in; a conv weight
// [out, in, kh, kw] is stored as out x (in*kh*kw); a bias [n] is 1 x n; an ensemble of K
// linear layers holds weight [K, out, in] as (K*out) x in and bias [K, out] as 1 x (K*out).
// Modules own their Parameters; a ParameterSet is a list of (full name, Parameter*) built
// from modules with a prefix, in PyTorch's state_dict naming ("0.weight", "0.ln.bias").
// Owner: nn. Threading: not thread-safe; the training thread owns parameters.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "nn/tensor.h"

namespace iwm::nn {

class Module;

struct Parameter {
  // rows*cols must equal the product of shape.
  Parameter(std::string name, std::vector<int64_t> shape, int64_t rows, int64_t cols);
  // Views of rows x cols floats at value and grad (owned elsewhere: a ParamStore).
  Parameter(std::string name, std::vector<int64_t> shape, float* value, float* grad, int64_t rows,
            int64_t cols);
  Parameter(const Parameter&) = default;  // a copy owns its tensors (even of a view)
  Parameter& operator=(const Parameter&) = default;
  Parameter(Parameter&&) = default;  // a moved view stays a view
  Parameter& operator=(Parameter&&) = default;

  std::string name;            // local name inside its module ("weight", "ln.bias")
  std::vector<int64_t> shape;  // PyTorch shape, for checkpoints
  Tensor value;
  Tensor grad;  // accumulated by Tape::Backward, cleared by ZeroGrad

  void ZeroGrad() { grad.SetZero(); }
};

class ParameterSet {
 public:
  ParameterSet() = default;

  // Adds every parameter of module, named prefix + local name (prefix "q." -> "q.0.weight").
  void Add(Module& module, const std::string& prefix = "");
  void Add(Parameter& p, const std::string& full_name);
  void Append(const ParameterSet& other, const std::string& prefix = "");

  size_t size() const { return items_.size(); }
  bool empty() const { return items_.empty(); }
  Parameter& operator[](size_t i) const { return *items_[i].second; }
  const std::string& name(size_t i) const { return items_[i].first; }
  const std::vector<std::pair<std::string, Parameter*>>& items() const { return items_; }
  // nullptr if absent.
  Parameter* Find(const std::string& full_name) const;

  int64_t NumElements() const;
  void ZeroGrad() const;

 private:
  std::vector<std::pair<std::string, Parameter*>> items_;
};

}  // namespace iwm::nn
