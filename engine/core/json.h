// JSON for the engine: Debian's nlohmann-json, plus file helpers that name the file in
// every error. Written files go through WriteFileAtomic. JsonFields reads values that came
// from a file (checkpoints, manifests) with their type and range checked, so a wrong type is
// "<who>: '<file>' key '<key>' must be ... (got ...)", never a raw nlohmann exception.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace iwm {

using Json = nlohmann::json;

// Parsing refuses documents nested deeper than this (objects and arrays), before the
// parser's recursion could exhaust the stack.
constexpr int kJsonMaxDepth = 512;

// Json::parse with the depth limit; errors start with `who` and name `source`.
Json ParseJson(const std::string& text, const std::string& who, const std::string& source);
Json ReadJsonFile(const std::string& path);
void WriteJsonFile(const std::string& path, const Json& value, int indent = 2);

class JsonFields {
 public:
  // j: an object read from `file` (not checked here: Object() and the constructor of the
  // caller's first reader fail if it is not one); prefix names nested keys ("buffer.").
  JsonFields(const Json& j, std::string who, std::string file, std::string prefix = "");

  bool Has(const char* key) const;
  const Json& At(const char* key) const;  // required, any type
  int64_t Int(const char* key, int64_t lo, int64_t hi) const;
  double Number(const char* key, double lo, double hi) const;  // finite, in [lo, hi]
  bool Bool(const char* key) const;
  std::string String(const char* key) const;
  std::vector<int64_t> IntArray(const char* key, int64_t lo, int64_t hi) const;
  std::vector<double> NumberArray(const char* key, double lo, double hi) const;
  JsonFields Object(const char* key) const;
  // An error about this object's key: "<who>: '<file>' key '<prefix><key>' <what...>".
  template <class... Args>
  [[noreturn]] void Fail(const char* key, Args&&... what) const;
  // Integer element of an array value: checks type and range, names the key and index.
  int64_t IntAt(const Json& v, const std::string& where, int64_t lo, int64_t hi) const;

  const Json& json() const { return j_; }
  const std::string& who() const { return who_; }
  const std::string& file() const { return file_; }
  const std::string& prefix() const { return prefix_; }

 private:
  const Json& j_;
  std::string who_, file_, prefix_;
};

}  // namespace iwm

#include "core/error.h"

namespace iwm {
template <class... Args>
[[noreturn]] void JsonFields::Fail(const char* key, Args&&... what) const {
  ::iwm::Fail(who_, ": '", file_, "' key '", prefix_, key, "' ", std::forward<Args>(what)...);
}
}  // namespace iwm
