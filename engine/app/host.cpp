#include "app/host.h"

#include <unistd.h>

#include <filesystem>

#include "bind/modules.h"

#ifndef IWM_SOURCE_ROOT
#define IWM_SOURCE_ROOT ""
#endif
#ifndef IWM_INSTALL_DATADIR
#define IWM_INSTALL_DATADIR "share/iwm"
#endif

namespace iwm::app {
namespace fs = std::filesystem;

namespace {
int MessageHandler(lua_State* L) {
  const char* msg = lua_tostring(L, 1);
  if (msg == nullptr) {
    if (luaL_callmeta(L, 1, "__tostring") && lua_type(L, -1) == LUA_TSTRING) return 1;
    msg = lua_pushfstring(L, "(error object is a %s value)", luaL_typename(L, 1));
  }
  luaL_traceback(L, L, msg, 1);
  return 1;
}

bool HasLuaDir(const fs::path& root) {
  std::error_code ec;
  return fs::exists(root / "lua" / "iwm", ec);
}
}  // namespace

std::string FindRoot(const std::string& argv0) {
  if (const char* env = std::getenv("IWM_ROOT")) return env;
  std::error_code ec;
  fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (ec) exe = fs::absolute(argv0, ec);
  const fs::path dir = exe.parent_path();
  const fs::path candidates[] = {dir / ".." / IWM_INSTALL_DATADIR, dir / "..", dir,
                                 fs::path(IWM_SOURCE_ROOT)};
  for (const auto& c : candidates)
    if (!c.empty() && HasLuaDir(c)) return fs::weakly_canonical(c, ec).string();
  return IWM_SOURCE_ROOT;
}

Host::Host(const std::string& argv0) : L_(luaL_newstate()), root_(FindRoot(argv0)) {
  luaL_openlibs(L_);
  bind::OpenModules(L_);
  // package.path: the project's lua/ first.
  lua_getglobal(L_, "package");
  lua_getfield(L_, -1, "path");
  const std::string old = lua_tostring(L_, -1);
  lua_pop(L_, 1);
  const std::string lua_dir = root_ + "/lua";
  const std::string path = lua_dir + "/?.lua;" + lua_dir + "/?/init.lua;" + old;
  lua_pushstring(L_, path.c_str());
  lua_setfield(L_, -2, "path");
  lua_pop(L_, 1);
  lua_getglobal(L_, "iwm");
  lua_pushstring(L_, root_.c_str());
  lua_setfield(L_, -2, "root");
  lua_newtable(L_);
  int i = 1;
  for (const auto& m : bind::BuiltModules()) {
    lua_pushstring(L_, m.c_str());
    lua_rawseti(L_, -2, i++);
  }
  lua_setfield(L_, -2, "modules");
  lua_pop(L_, 1);
  // The Lua half of the iwm module (pure-Lua helpers), if present.
  if (fs::exists(lua_dir + "/iwm/prelude.lua")) {
    lua_getglobal(L_, "require");
    lua_pushstring(L_, "iwm.prelude");
    if (PCall(1, 0) != LUA_OK) {
      fprintf(stderr, "iwm: cannot load lua/iwm/prelude.lua: %s\n", error_.c_str());
    }
  }
}

Host::~Host() { lua_close(L_); }

int Host::PCall(int nargs, int nresults) {
  const int base = lua_gettop(L_) - nargs;
  lua_pushcfunction(L_, MessageHandler);
  lua_insert(L_, base);
  const int status = lua_pcall(L_, nargs, nresults, base);
  lua_remove(L_, base);
  if (status != LUA_OK) {
    const char* msg = lua_tostring(L_, -1);
    error_ = msg ? msg : "(error without message)";
    lua_pop(L_, 1);
  }
  return status;
}

void Host::SetArgs(const std::string& exe, const std::string& script,
                   const std::vector<std::string>& args) {
  lua_createtable(L_, static_cast<int>(args.size()), 2);
  lua_pushstring(L_, exe.c_str());
  lua_rawseti(L_, -2, -1);
  lua_pushstring(L_, script.c_str());
  lua_rawseti(L_, -2, 0);
  for (size_t i = 0; i < args.size(); ++i) {
    lua_pushstring(L_, args[i].c_str());
    lua_rawseti(L_, -2, static_cast<lua_Integer>(i + 1));
  }
  lua_setglobal(L_, "arg");
}

bool Host::RunFile(const std::string& path, const std::vector<std::string>& args) {
  const int st = path == "-" ? luaL_loadfile(L_, nullptr) : luaL_loadfile(L_, path.c_str());
  if (st != LUA_OK) {
    error_ = lua_tostring(L_, -1);
    lua_pop(L_, 1);
    return false;
  }
  for (const auto& a : args) lua_pushstring(L_, a.c_str());
  return PCall(static_cast<int>(args.size()), 0) == LUA_OK;
}

bool Host::RunString(const std::string& code, const std::string& chunkname) {
  if (luaL_loadbuffer(L_, code.data(), code.size(), chunkname.c_str()) != LUA_OK) {
    error_ = lua_tostring(L_, -1);
    lua_pop(L_, 1);
    return false;
  }
  return PCall(0, 0) == LUA_OK;
}

}  // namespace iwm::app
