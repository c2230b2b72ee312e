// iwm::Error and IWM_CHECK: the one exception type of the engine.
// Messages are worded "<lua-facing name>: <what> (got X, expected Y)" (STYLE.md), so a
// binding can pass them to Lua unchanged. IWM_CHECK stays on in release builds.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace iwm {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

namespace detail {
template <class... Args>
std::string Concat(Args&&... args) {
  std::ostringstream os;
  (os << ... << std::forward<Args>(args));
  return os.str();
}
}  // namespace detail

// Throws iwm::Error with the streamed arguments as its message.
template <class... Args>
[[noreturn]] void Fail(Args&&... args) {
  throw Error(detail::Concat(std::forward<Args>(args)...));
}

}  // namespace iwm

// IWM_CHECK(cond, "name: what (got ", x, ", expected ", y, ")")
#define IWM_CHECK(cond, ...)    \
  do {                          \
    if (!(cond)) [[unlikely]] { \
      ::iwm::Fail(__VA_ARGS__); \
    }                           \
  } while (0)
