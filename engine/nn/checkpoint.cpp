#include "nn/checkpoint.h"

#include <cmath>
#include <cstring>
#include <set>
#include <sstream>

#include "core/error.h"

namespace iwm::nn {

std::vector<NamedTensor> TensorsOf(const ParameterSet& params, const std::string& prefix) {
  std::vector<NamedTensor> out;
  for (const auto& [name, p] : params.items())
    out.push_back({prefix + name, p->shape, p->value.data()});
  return out;
}

std::vector<NamedTensor> TensorsOf(const ParamStore& store, float* base, const std::string& prefix,
                                   bool non_negative) {
  std::vector<NamedTensor> out;
  for (const ParamInfo& p : store.params())
    out.push_back({prefix + p.name, p.shape, base + p.offset, non_negative});
  return out;
}

void AddTensors(const std::vector<NamedTensor>& tensors, TensorMap& out) {
  for (const NamedTensor& t : tensors) {
    IWM_CHECK(!out.count(t.name), "nn.save: duplicate tensor name '", t.name, "'");
    out[t.name] = {DType::kF32, t.shape, t.data};
  }
}

void LoadTensors(const SafetensorsFile& file, const std::vector<NamedTensor>& tensors,
                 const std::string& prefix, bool strict, const char* who) {
  std::ostringstream diff;
  int problems = 0;
  auto note = [&](const std::string& s) {
    if (problems < 20) diff << (problems ? "; " : "") << s;
    ++problems;
  };
  std::set<std::string> wanted;
  for (const NamedTensor& e : tensors) {
    wanted.insert(e.name);
    auto it = file.tensors().find(e.name);
    if (it == file.tensors().end()) {
      note("missing '" + e.name + "' (expected F32 " + ShapeString(e.shape) + ")");
      continue;
    }
    const TensorView& v = it->second;
    if (v.dtype != DType::kF32) {
      note("'" + e.name + "' has dtype " + DTypeName(v.dtype) + " (expected F32)");
    } else if (v.shape != e.shape) {
      note("'" + e.name + "' has shape " + ShapeString(v.shape) + " (expected " +
           ShapeString(e.shape) + ")");
    }
  }
  if (strict) {
    for (const auto& [name, v] : file.tensors()) {
      if (name.compare(0, prefix.size(), prefix) == 0 && !wanted.count(name)) {
        note("unexpected '" + name + "' " + DTypeName(v.dtype) + " " + ShapeString(v.shape));
      }
    }
  }
  if (problems > 0) {
    if (problems > 20) diff << "; and " << problems - 20 << " more";
    Fail(who, ": checkpoint '", file.path(), "' does not match: ", diff.str());
  }
  // Values are read with memcpy: the file's data need not be 4-byte aligned.
  for (const NamedTensor& e : tensors) {
    const TensorView& v = file.tensors().at(e.name);
    const char* bytes = static_cast<const char*>(v.data);
    for (size_t i = 0, n = v.nbytes() / sizeof(float); i < n; ++i) {
      float x;
      std::memcpy(&x, bytes + i * sizeof(float), sizeof x);
      IWM_CHECK(std::isfinite(x) && !(e.non_negative && x < 0), who, ": '", file.path(),
                "' tensor '", e.name, "' element ", i, " is ", x, " (expected a finite",
                e.non_negative ? ", non-negative" : "", " value)");
    }
  }
  for (const NamedTensor& e : tensors) {
    const TensorView& v = file.tensors().at(e.name);
    std::memcpy(e.data, v.data, v.nbytes());
  }
}

void LoadParameters(const SafetensorsFile& file, const ParameterSet& params,
                    const std::string& prefix, bool strict) {
  LoadTensors(file, TensorsOf(params, prefix), prefix, strict, "nn.load");
}

namespace {
// Adam's moments, "<prefix><param name>.exp_avg" and ".exp_avg_sq".
std::vector<NamedTensor> MomentTensors(Adam& adam, const std::string& prefix) {
  std::vector<NamedTensor> out;
  AdamMoments& mo = adam.moments();
  for (const Adam::Slot& s : adam.slots()) {
    out.push_back({prefix + s.name + ".exp_avg", s.param->shape, mo.m.data() + s.offset});
    out.push_back({prefix + s.name + ".exp_avg_sq", s.param->shape, mo.v.data() + s.offset, true});
  }
  return out;
}

// Adam moments and step count; `storage` receives the step tensor and must outlive out.
void AddAdamState(const Adam& adam, const std::string& prefix, TensorMap& out,
                  std::vector<int64_t>& storage) {
  storage.assign(1, adam.steps());
  TensorView step;
  step.dtype = DType::kI64;
  step.shape = {1};
  step.data = storage.data();
  out[prefix + "step"] = step;
  AddTensors(MomentTensors(const_cast<Adam&>(adam), prefix), out);
}

void LoadAdamState(const SafetensorsFile& file, Adam& adam, const std::string& prefix) {
  const TensorView& step = file.Get(prefix + "step", DType::kI64, {1});
  // The step tensor sits under the prefix too; the strict check must not flag it.
  LoadTensors(file, MomentTensors(adam, prefix), prefix, false, "nn.load");
  int64_t steps;
  std::memcpy(&steps, step.data, sizeof(steps));
  IWM_CHECK(steps >= 0, "nn.load: '", prefix, "step' is negative (got ", steps, ")");
  adam.set_steps(steps);
}
}  // namespace

void SaveCheckpoint(const std::string& path, const ParameterSet& params, const Adam* adam,
                    const Metadata& metadata) {
  TensorMap map;
  AddTensors(TensorsOf(params), map);
  std::vector<int64_t> storage;
  if (adam) AddAdamState(*adam, "optim.", map, storage);
  SaveSafetensors(path, map, metadata);
}

void LoadCheckpoint(const std::string& path, const ParameterSet& params, Adam* adam) {
  auto file = SafetensorsFile::Open(path);
  // Parameters: strict about everything that is not optimiser state.
  {
    std::ostringstream extra;
    int n = 0;
    for (const auto& [name, v] : file->tensors()) {
      if (name.compare(0, 6, "optim.") == 0) continue;
      if (!params.Find(name)) extra << (n++ ? ", " : "") << "'" << name << "'";
    }
    IWM_CHECK(n == 0, "nn.load: checkpoint '", path, "' does not match: unexpected ", extra.str());
  }
  if (adam) {
    IWM_CHECK(file->Has("optim.step"), "nn.load: checkpoint '", path,
              "' holds no optimiser state (expected 'optim.step')");
  }
  LoadTensors(*file, TensorsOf(params), "", false, "nn.load");
  if (adam) LoadAdamState(*file, *adam, "optim.");
}

}  // namespace iwm::nn
