#include "nn/checkpoint.h"

#include <cstring>
#include <set>
#include <sstream>

#include "core/error.h"

namespace iwm::nn {
namespace {

TensorView ViewOf(const Tensor& t, const std::vector<int64_t>& shape) {
  TensorView v;
  v.dtype = DType::kF32;
  v.shape = shape;
  v.data = t.data();
  return v;
}

struct Expect {
  std::string name;
  std::vector<int64_t> shape;
  Tensor* dst;
};

// Checks every expected tensor, lists all differences, then copies (all or nothing).
void LoadAll(const SafetensorsFile& file, const std::vector<Expect>& expect,
             const std::string& prefix, bool strict) {
  std::ostringstream diff;
  int problems = 0;
  auto note = [&](const std::string& s) {
    if (problems < 20) diff << (problems ? "; " : "") << s;
    ++problems;
  };
  std::set<std::string> wanted;
  for (const Expect& e : expect) {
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
    Fail("nn.load: checkpoint '", file.path(), "' does not match: ", diff.str());
  }
  for (const Expect& e : expect) {
    const TensorView& v = file.tensors().at(e.name);
    std::memcpy(e.dst->data(), v.data, v.nbytes());
  }
}

}  // namespace

void AddParameters(const ParameterSet& params, const std::string& prefix, TensorMap& out) {
  for (const auto& [name, p] : params.items()) {
    const std::string full = prefix + name;
    IWM_CHECK(!out.count(full), "nn.save: duplicate tensor name '", full, "'");
    out[full] = ViewOf(p->value, p->shape);
  }
}

void LoadParameters(const SafetensorsFile& file, const ParameterSet& params,
                    const std::string& prefix, bool strict) {
  std::vector<Expect> expect;
  for (const auto& [name, p] : params.items())
    expect.push_back({prefix + name, p->shape, &p->value});
  LoadAll(file, expect, prefix, strict);
}

void AddAdamState(const Adam& adam, const std::string& prefix, TensorMap& out,
                  std::vector<int64_t>& storage) {
  storage.assign(1, adam.steps());
  TensorView step;
  step.dtype = DType::kI64;
  step.shape = {1};
  step.data = storage.data();
  out[prefix + "step"] = step;
  for (const Adam::Slot& s : adam.slots()) {
    out[prefix + s.name + ".exp_avg"] = ViewOf(s.m, s.param->shape);
    out[prefix + s.name + ".exp_avg_sq"] = ViewOf(s.v, s.param->shape);
  }
}

void LoadAdamState(const SafetensorsFile& file, Adam& adam, const std::string& prefix) {
  const TensorView& step = file.Get(prefix + "step", DType::kI64, {1});
  std::vector<Expect> expect;
  for (Adam::Slot& s : adam.slots()) {
    expect.push_back({prefix + s.name + ".exp_avg", s.param->shape, &s.m});
    expect.push_back({prefix + s.name + ".exp_avg_sq", s.param->shape, &s.v});
  }
  // The step tensor sits under the prefix too; LoadAll's strict check must not flag it.
  std::vector<Expect> all = expect;
  LoadAll(file, all, prefix, false);
  int64_t steps;
  std::memcpy(&steps, step.data, sizeof(steps));
  IWM_CHECK(steps >= 0, "nn.load: '", prefix, "step' is negative (got ", steps, ")");
  adam.set_steps(steps);
}

void SaveCheckpoint(const std::string& path, const ParameterSet& params, const Adam* adam,
                    const Metadata& metadata) {
  TensorMap map;
  AddParameters(params, "", map);
  std::vector<int64_t> storage;
  if (adam) AddAdamState(*adam, "optim.", map, storage);
  SaveSafetensors(path, map, metadata);
}

void LoadCheckpoint(const std::string& path, const ParameterSet& params, Adam* adam) {
  auto file = SafetensorsFile::Open(path);
  // Parameters: strict about everything that is not optimiser state.
  std::vector<Expect> expect;
  for (const auto& [name, p] : params.items()) expect.push_back({name, p->shape, &p->value});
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
  LoadAll(*file, expect, "", false);
  if (adam) LoadAdamState(*file, *adam, "optim.");
}

}  // namespace iwm::nn
