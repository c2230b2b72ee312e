#include "assets/yaml_lite.h"

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <vector>

#include "core/atomic_file.h"
#include "core/error.h"

namespace iwm::assets {
namespace {

std::string Trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}

// Removes a trailing comment that is outside quotes.
std::string StripComment(const std::string& s) {
  char quote = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (quote) {
      if (c == quote) quote = 0;
    } else if (c == '\'' || c == '"') {
      quote = c;
    } else if (c == '#' && (i == 0 || s[i - 1] == ' ' || s[i - 1] == '\t')) {
      return s.substr(0, i);
    }
  }
  return s;
}

// YAML 1.2 core-schema number without its sign: digits with an optional fraction and
// exponent, or a fraction alone (".5"). strtod also takes "inf", "nan" and hex floats.
bool IsCoreNumber(const std::string& s) {
  size_t i = 0, digits = 0;
  auto run = [&] {
    const size_t start = i;
    while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i;
    return i - start;
  };
  digits += run();
  if (i < s.size() && s[i] == '.') {
    ++i;
    digits += run();
  }
  if (digits == 0) return false;
  if (i < s.size() && (s[i] == 'e' || s[i] == 'E')) {
    ++i;
    if (i < s.size() && (s[i] == '+' || s[i] == '-')) ++i;
    if (run() == 0) return false;
  }
  return i == s.size();
}

Json Scalar(const std::string& raw, const std::string& where) {
  const std::string v = Trim(raw);
  if (v.size() >= 2 && (v.front() == '\'' || v.front() == '"')) {
    IWM_CHECK(v.back() == v.front(), where, ": unterminated quoted scalar ", v);
    return Json(v.substr(1, v.size() - 2));
  }
  IWM_CHECK(v.empty() || (v[0] != '[' && v[0] != '{' && v[0] != '&' && v[0] != '*' && v[0] != '|' &&
                          v[0] != '>'),
            where, ": unsupported YAML construct '", v, "' (expected a plain or quoted scalar)");
  if (v.empty() || v == "~" || v == "null") return Json(nullptr);
  if (v == "true") return Json(true);
  if (v == "false") return Json(false);
  // YAML 1.2's core schema spells infinity and NaN .inf, -.inf and .nan (strtod's "inf" and
  // "nan" are plain strings there); a reader that needs a finite value rejects them by name.
  const size_t sign = (v[0] == '-' || v[0] == '+') ? 1 : 0;
  const std::string mag = v.substr(sign);
  if (mag == ".inf" || mag == ".Inf" || mag == ".INF")
    return Json(v[0] == '-' ? -HUGE_VAL : HUGE_VAL);
  if (sign == 0 && (v == ".nan" || v == ".NaN" || v == ".NAN")) return Json(std::nan(""));
  if (IsCoreNumber(mag)) {
    // Keep ids like 00470 as strings: a leading zero followed by a digit is not a number here.
    const bool leading_zero = mag.size() > 1 && mag[0] == '0' && mag[1] >= '0' && mag[1] <= '9';
    if (!leading_zero) return Json(std::strtod(v.c_str(), nullptr));
  }
  return Json(v);
}

}  // namespace

Json ParseYamlLite(const std::string& text, const std::string& name) {
  Json root = Json::object();
  struct Frame {
    int indent;
    Json* node;
  };
  std::vector<Frame> stack{{-1, &root}};
  std::istringstream in(text);
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const std::string where = name + ":" + std::to_string(lineno);
    IWM_CHECK(line.find('\t') == std::string::npos || Trim(line).empty(), where,
              ": tab in indentation (YAML needs spaces)");
    const std::string body = StripComment(line);
    if (Trim(body).empty()) continue;
    if (Trim(body) == "---") continue;
    const int indent = static_cast<int>(body.find_first_not_of(' '));
    const std::string content = Trim(body);
    IWM_CHECK(content[0] != '-', where, ": YAML lists are not supported (got '", content, "')");
    while (stack.size() > 1 && indent <= stack.back().indent) stack.pop_back();
    // Find the key's colon (outside quotes).
    size_t colon = std::string::npos;
    char quote = 0;
    for (size_t i = 0; i < content.size(); ++i) {
      const char c = content[i];
      if (quote) {
        if (c == quote) quote = 0;
      } else if (c == '\'' || c == '"') {
        quote = c;
      } else if (c == ':' && (i + 1 == content.size() || content[i + 1] == ' ')) {
        colon = i;
        break;
      }
    }
    IWM_CHECK(colon != std::string::npos, where, ": expected 'key: value' or 'key:' (got '",
              content, "')");
    std::string key = Trim(content.substr(0, colon));
    if (key.size() >= 2 && (key.front() == '\'' || key.front() == '"') && key.back() == key.front())
      key = key.substr(1, key.size() - 2);
    IWM_CHECK(!key.empty(), where, ": empty key");
    Json* parent = stack.back().node;
    IWM_CHECK(parent->is_object(), where, ": key '", key, "' under a scalar");
    IWM_CHECK(!parent->contains(key), where, ": duplicate key '", key, "'");
    const std::string rest = Trim(content.substr(colon + 1));
    if (rest.empty()) {
      (*parent)[key] = Json::object();
      stack.push_back({indent, &(*parent)[key]});
    } else {
      (*parent)[key] = Scalar(rest, where);
    }
  }
  return root;
}

Json ReadYamlLiteFile(const std::string& path) { return ParseYamlLite(ReadFile(path), path); }

}  // namespace iwm::assets
