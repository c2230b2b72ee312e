// Checkpoints of parameter sets and Adam moments in safetensors (core/safetensors.h),
// tensors named as in PyTorch with their PyTorch shapes, so torch and JAX tools read them.
// Loading is strict: every expected tensor must be present with dtype F32 and the same
// shape, and (when strict) no other tensor may sit under the prefix; the error lists every
// difference: "nn.load: checkpoint 'f.safetensors' does not match: missing 'q.0.weight'
// (expected F32 [5, 512, 518]); 'pi.2.bias' has shape [12] (expected [14]); unexpected
// 'foo'". Nothing is modified unless everything matches.
// Adam state: "<prefix><param name>.exp_avg", ".exp_avg_sq" and "<prefix>step" (I64 [1]).
// Owner: nn. Threading: training thread.
#pragma once

#include <string>

#include "core/safetensors.h"
#include "nn/block.h"
#include "nn/optim.h"
#include "nn/parameter.h"

namespace iwm::nn {

// One float32 tensor of a checkpoint: its name in the file, its shape and its values. The one
// path by which parameter sets (iwm.nn) and ParamStores (the world model) reach a file.
struct NamedTensor {
  std::string name;
  std::vector<int64_t> shape;
  float* data = nullptr;
  bool non_negative = false;  // e.g. Adam's second moments
};
// A parameter set's values, named prefix + name.
std::vector<NamedTensor> TensorsOf(const ParameterSet& params, const std::string& prefix = "");
// A buffer laid out like store (its values, gradients or an optimiser moment), named prefix +
// parameter name.
std::vector<NamedTensor> TensorsOf(const ParamStore& store, float* base,
                                   const std::string& prefix = "", bool non_negative = false);
// Adds views (no copy) of the tensors to out; a name already there is an error.
void AddTensors(const std::vector<NamedTensor>& tensors, TensorMap& out);
// Checks every tensor against the file, all differences named in one error ("<who>:
// checkpoint '<file>' does not match: missing 'x' (expected F32 [2, 3]); 'y' has shape ...;
// unexpected 'z'" (strict: tensors under prefix that are not listed), "<who>: '<file>' tensor
// 'x' element 4 is nan (expected a finite value)"), then copies them all. Nothing is
// modified unless everything matches.
void LoadTensors(const SafetensorsFile& file, const std::vector<NamedTensor>& tensors,
                 const std::string& prefix, bool strict, const char* who);

// Copies matching tensors from file into params (all-or-nothing, see above). strict: also
// fail on tensors under prefix that params do not name.
void LoadParameters(const SafetensorsFile& file, const ParameterSet& params,
                    const std::string& prefix = "", bool strict = true);

// Whole-file helpers: a parameter set (and optionally an optimiser under "optim.").
void SaveCheckpoint(const std::string& path, const ParameterSet& params, const Adam* adam = nullptr,
                    const Metadata& metadata = {});
void LoadCheckpoint(const std::string& path, const ParameterSet& params, Adam* adam = nullptr);

}  // namespace iwm::nn
