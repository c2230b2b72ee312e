#include "core/json.h"

#include <cmath>

#include "core/atomic_file.h"
#include "core/error.h"

namespace iwm {

namespace {
// Nesting depth of the text's arrays and objects (strings skipped), stopping at `limit`.
int NestingDepth(const std::string& text, int limit) {
  int depth = 0, max_depth = 0;
  bool in_string = false;
  for (size_t i = 0; i < text.size() && max_depth <= limit; ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\')
        ++i;
      else if (c == '"')
        in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      max_depth = std::max(max_depth, ++depth);
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return max_depth;
}
}  // namespace

Json ParseJson(const std::string& text, const std::string& who, const std::string& source) {
  IWM_CHECK(NestingDepth(text, kJsonMaxDepth) <= kJsonMaxDepth, who, ": ", source,
            " nests arrays and objects too deeply (expected at most ", kJsonMaxDepth, " levels)");
  try {
    return Json::parse(text);
  } catch (const std::exception& e) {
    Fail(who, ": ", source, " is not valid JSON (", e.what(), ")");
  }
}

Json ReadJsonFile(const std::string& path) {
  return ParseJson(ReadFile(path), "json", "'" + path + "'");
}

void WriteJsonFile(const std::string& path, const Json& value, int indent) {
  WriteFileAtomic(path, value.dump(indent) + "\n");
}

// ---------------- JsonFields ----------------
JsonFields::JsonFields(const Json& j, std::string who, std::string file, std::string prefix)
    : j_(j), who_(std::move(who)), file_(std::move(file)), prefix_(std::move(prefix)) {
  if (!j_.is_object())
    ::iwm::Fail(who_, ": '", file_, "' ",
                prefix_.empty() ? "" : "key '" + prefix_.substr(0, prefix_.size() - 1) + "' ",
                "must be an object (got ", j_.type_name(), ")");
}

bool JsonFields::Has(const char* key) const { return j_.contains(key); }

const Json& JsonFields::At(const char* key) const {
  auto it = j_.find(key);
  if (it == j_.end()) Fail(key, "is missing");
  return *it;
}

int64_t JsonFields::IntAt(const Json& v, const std::string& where, int64_t lo, int64_t hi) const {
  const bool integral =
      v.is_number_integer() ||
      (v.is_number_float() && std::isfinite(v.get<double>()) &&
       v.get<double>() == std::floor(v.get<double>()) && std::fabs(v.get<double>()) < 9.0e15);
  if (!integral) Fail(where.c_str(), "must be an integer (got ", v.dump(), ")");
  const int64_t x = v.is_number_unsigned() && v.get<uint64_t>() > uint64_t(INT64_MAX)
                        ? INT64_MAX
                        : (v.is_number_float() ? int64_t(v.get<double>()) : v.get<int64_t>());
  if (x < lo || x > hi)
    Fail(where.c_str(), "out of range (got ", v.dump(), ", expected ", lo, "..", hi, ")");
  return x;
}

int64_t JsonFields::Int(const char* key, int64_t lo, int64_t hi) const {
  return IntAt(At(key), key, lo, hi);
}

double JsonFields::Number(const char* key, double lo, double hi) const {
  const Json& v = At(key);
  if (!v.is_number()) Fail(key, "must be a number (got ", v.type_name(), ")");
  const double x = v.get<double>();
  if (!std::isfinite(x) || x < lo || x > hi)
    Fail(key, "out of range (got ", v.dump(), ", expected a finite number in ", lo, "..", hi, ")");
  return x;
}

bool JsonFields::Bool(const char* key) const {
  const Json& v = At(key);
  if (!v.is_boolean()) Fail(key, "must be a boolean (got ", v.type_name(), ")");
  return v.get<bool>();
}

std::string JsonFields::String(const char* key) const {
  const Json& v = At(key);
  if (!v.is_string()) Fail(key, "must be a string (got ", v.type_name(), ")");
  return v.get<std::string>();
}

std::vector<int64_t> JsonFields::IntArray(const char* key, int64_t lo, int64_t hi) const {
  const Json& v = At(key);
  if (!v.is_array()) Fail(key, "must be an array (got ", v.type_name(), ")");
  std::vector<int64_t> out;
  out.reserve(v.size());
  for (size_t i = 0; i < v.size(); ++i)
    out.push_back(IntAt(v[i], std::string(key) + "[" + std::to_string(i + 1) + "]", lo, hi));
  return out;
}

std::vector<double> JsonFields::NumberArray(const char* key, double lo, double hi) const {
  const Json& v = At(key);
  if (!v.is_array()) Fail(key, "must be an array (got ", v.type_name(), ")");
  std::vector<double> out;
  out.reserve(v.size());
  for (size_t i = 0; i < v.size(); ++i) {
    const double x = v[i].is_number() ? v[i].get<double>() : NAN;
    if (!std::isfinite(x) || x < lo || x > hi)
      Fail(key, "entry ", i + 1, " out of range (got ", v[i].dump(),
           ", expected a finite number in ", lo, "..", hi, ")");
    out.push_back(x);
  }
  return out;
}

JsonFields JsonFields::Object(const char* key) const {
  return JsonFields(At(key), who_, file_, prefix_ + key + ".");
}

}  // namespace iwm
