#include "app/repl.h"

#include <editline/readline.h>
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <vector>

namespace iwm::app {
namespace {

lua_State* g_repl_state = nullptr;

void StopHook(lua_State* L, lua_Debug*) {
  lua_sethook(L, nullptr, 0, 0);
  luaL_error(L, "interrupted!");
}

void OnSigint(int) {
  if (g_repl_state)
    lua_sethook(g_repl_state, StopHook, LUA_MASKCALL | LUA_MASKRET | LUA_MASKCOUNT, 1);
}

// Tab completion: the word before the cursor (a dotted or colon name) goes to iwm.complete
// (lua/iwm/help.lua), which lists globals, table fields and methods of objects. libedit calls
// this on the main thread while readline() waits, never while a chunk runs.
std::vector<std::string> g_matches;

char* NextMatch(const char*, int state) {
  static size_t next = 0;
  if (state == 0) next = 0;
  if (next >= g_matches.size()) return nullptr;
  return strdup(g_matches[next++].c_str());
}

char** Complete(const char* text, int, int) {
  rl_attempted_completion_over = 1;  // never fall back to file names
  g_matches.clear();
  lua_State* L = g_repl_state;
  if (L == nullptr) return nullptr;
  const int top = lua_gettop(L);
  lua_getglobal(L, "iwm");
  if (lua_istable(L, -1)) {
    lua_getfield(L, -1, "complete");
    lua_pushstring(L, text);
    if (lua_pcall(L, 1, 1, 0) == LUA_OK && lua_istable(L, -1)) {
      const lua_Integer n = static_cast<lua_Integer>(lua_rawlen(L, -1));
      for (lua_Integer i = 1; i <= n; ++i) {
        lua_rawgeti(L, -1, i);
        if (const char* s = lua_tostring(L, -1)) g_matches.emplace_back(s);
        lua_pop(L, 1);
      }
    }
  }
  lua_settop(L, top);
  if (g_matches.empty()) return nullptr;
  return rl_completion_matches(text, NextMatch);
}

void SetUpCompletion() {
  // Dots and colons stay inside a word, so "iwm.sim.po" and "pool:st" complete whole.
  rl_basic_word_break_characters = " \t\n\"\\'`@$><=;|&{(,)+-*/%^~#[]}";
  rl_completion_append_character = '\0';
  rl_attempted_completion_function = Complete;
}

bool ReadLine(bool interactive, const char* prompt, std::string& out) {
  if (interactive) {
    char* line = readline(prompt);
    if (!line) return false;
    out = line;
    std::free(line);
    return true;
  }
  if (!std::getline(std::cin, out)) return false;
  return true;
}

// True if the chunk failed to compile only because it is incomplete.
bool Incomplete(lua_State* L, int status) {
  if (status != LUA_ERRSYNTAX) return false;
  size_t len;
  const char* msg = lua_tolstring(L, -1, &len);
  static const char kEof[] = "<eof>";
  const size_t k = sizeof(kEof) - 1;
  if (len >= k && std::strcmp(msg + len - k, kEof) == 0) {
    lua_pop(L, 1);
    return true;
  }
  return false;
}

// Compiles `line` (plus continuation lines) into a function on the stack.
// Returns LUA_OK, a compile error status (message on stack), or -1 at end of input.
int LoadChunk(lua_State* L, bool interactive, std::string line, std::string& history_entry) {
  if (!line.empty() && line[0] == '=') line = "return " + line.substr(1);
  // Expression first.
  const std::string ret = "return " + line + ";";
  if (luaL_loadbuffer(L, ret.data(), ret.size(), "=stdin") == LUA_OK) {
    history_entry = line;
    return LUA_OK;
  }
  lua_pop(L, 1);
  std::string buf = line;
  for (;;) {
    const int st = luaL_loadbuffer(L, buf.data(), buf.size(), "=stdin");
    if (!Incomplete(L, st)) {
      history_entry = buf;
      return st;
    }
    std::string more;
    if (!ReadLine(interactive, ">> ", more)) {
      history_entry = buf;
      // Compile once more to report the incomplete chunk as an error.
      return luaL_loadbuffer(L, buf.data(), buf.size(), "=stdin");
    }
    buf += "\n" + more;
  }
}

void PrintResults(Host& host, int n) {
  lua_State* L = host.L();
  if (n == 0) return;
  // Pretty printer from lua/iwm/prelude.lua when there is one, else print.
  lua_getglobal(L, "iwm");
  lua_getfield(L, -1, "_repl_print");
  lua_remove(L, -2);
  if (!lua_isfunction(L, -1)) {
    lua_pop(L, 1);
    lua_getglobal(L, "print");
  }
  lua_insert(L, -(n + 1));
  if (host.PCall(n, 0) != LUA_OK)
    std::fprintf(stderr, "error printing result: %s\n", host.error().c_str());
}

std::string HistoryPath() {
  const char* home = std::getenv("HOME");
  return home ? std::string(home) + "/.iwm_history" : std::string();
}

}  // namespace

int RunRepl(Host& host, bool interactive) {
  lua_State* L = host.L();
  g_repl_state = L;
  struct sigaction sa {};
  sa.sa_handler = OnSigint;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  const std::string hist = HistoryPath();
  if (interactive) {
    lua_getglobal(L, "iwm");
    lua_getfield(L, -1, "version");
    std::printf("InsertionWM %s (Lua 5.4). Expressions print their value; Ctrl-D exits.\n",
                lua_tostring(L, -1));
    lua_pop(L, 2);
    SetUpCompletion();
    using_history();
    stifle_history(1000);
    if (!hist.empty()) read_history(hist.c_str());
  }
  std::string line;
  while (ReadLine(interactive, "> ", line)) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::string entry;
    const int top = lua_gettop(L);
    const int st = LoadChunk(L, interactive, line, entry);
    if (interactive && !entry.empty()) add_history(entry.c_str());
    if (st != LUA_OK) {
      std::fprintf(stderr, "%s\n", lua_tostring(L, -1));
      lua_settop(L, top);
      continue;
    }
    if (host.PCall(0, LUA_MULTRET) != LUA_OK) {
      std::fprintf(stderr, "%s\n", host.error().c_str());
    } else {
      PrintResults(host, lua_gettop(L) - top);
    }
    lua_settop(L, top);
    std::fflush(stdout);
    std::fflush(stderr);
  }
  if (interactive) {
    std::printf("\n");
    if (!hist.empty()) write_history(hist.c_str());
  }
  signal(SIGINT, SIG_DFL);
  g_repl_state = nullptr;
  return 0;
}

}  // namespace iwm::app
