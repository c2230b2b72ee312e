#include "nn/parameter.h"

#include "core/error.h"
#include "core/safetensors.h"
#include "nn/layers.h"

namespace iwm::nn {

Parameter::Parameter(std::string name_in, std::vector<int64_t> shape_in, int64_t rows, int64_t cols)
    : name(std::move(name_in)), shape(std::move(shape_in)), value(rows, cols), grad(rows, cols) {
  IWM_CHECK(NumElements(shape) == rows * cols, "nn.parameter: '", name, "' shape ",
            ShapeString(shape), " does not fill ", rows, " x ", cols);
}

Parameter::Parameter(std::string name_in, std::vector<int64_t> shape_in, float* v, float* g,
                     int64_t rows, int64_t cols)
    : name(std::move(name_in)),
      shape(std::move(shape_in)),
      value(Tensor::View(v, rows, cols)),
      grad(Tensor::View(g, rows, cols)) {}

void ParameterSet::Add(Module& module, const std::string& prefix) {
  module.CollectParameters(*this, prefix);
}

void ParameterSet::Add(Parameter& p, const std::string& full_name) {
  IWM_CHECK(Find(full_name) == nullptr, "nn.parameters: duplicate name '", full_name, "'");
  items_.emplace_back(full_name, &p);
}

void ParameterSet::Append(const ParameterSet& other, const std::string& prefix) {
  for (const auto& [n, p] : other.items_) Add(*p, prefix + n);
}

Parameter* ParameterSet::Find(const std::string& full_name) const {
  for (const auto& [n, p] : items_) {
    if (n == full_name) return p;
  }
  return nullptr;
}

int64_t ParameterSet::NumElements() const {
  int64_t n = 0;
  for (const auto& item : items_) n += item.second->value.size();
  return n;
}

void ParameterSet::ZeroGrad() const {
  for (const auto& item : items_) item.second->ZeroGrad();
}

}  // namespace iwm::nn
