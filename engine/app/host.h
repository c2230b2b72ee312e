// Host: owns the lua_State of the iwm executable. Opens the standard libraries and the
// iwm modules, points package.path at the project's lua/ directory (installed tree or
// source tree, found from the executable's location), sets iwm.root, and runs chunks
// under a message handler that appends a traceback. Main thread only.
#pragma once

#include <lua.hpp>
#include <string>
#include <vector>

namespace iwm::app {

class Host {
 public:
  explicit Host(const std::string& argv0);
  ~Host();
  Host(const Host&) = delete;
  Host& operator=(const Host&) = delete;

  lua_State* L() { return L_; }
  const std::string& root() const { return root_; }

  // Sets the global `arg` as lua.c does: arg[0] = script, arg[1..] = args, arg[-1] = exe.
  void SetArgs(const std::string& exe, const std::string& script,
               const std::vector<std::string>& args);
  // Runs a file or a chunk; on error returns false and stores "msg\ntraceback" in error().
  bool RunFile(const std::string& path, const std::vector<std::string>& args);
  bool RunString(const std::string& code, const std::string& chunkname);
  // Calls the function on top of the stack (with nargs above it) under the traceback handler.
  int PCall(int nargs, int nresults);
  const std::string& error() const { return error_; }

 private:
  lua_State* L_;
  std::string root_;
  std::string error_;
};

// The project root: the directory holding lua/, scenes/, models/ and scripts/.
std::string FindRoot(const std::string& argv0);

}  // namespace iwm::app
