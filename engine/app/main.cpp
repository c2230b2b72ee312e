// iwm: the InsertionWM executable. See Usage() below and docs/lua-api.md.
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "app/host.h"
#include "app/repl.h"
#include "bind/modules.h"
#include "core/log.h"

namespace {

void Usage(FILE* out) {
  std::fprintf(out,
               "usage: iwm [options] [script.lua [args...]]\n"
               "  iwm                    interactive REPL (reads stdin line by line when piped)\n"
               "  iwm script.lua a b     run a script; `arg` holds its arguments as in lua\n"
               "  iwm -                  run stdin as a script\n"
               "  iwm -e CODE            run CODE (may be repeated; runs before a script)\n"
               "  iwm -i                 enter the REPL after -e / the script\n"
               "  iwm --version          print the version\n"
               "  iwm --help             this text\n"
               "environment: IWM_THREADS (worker threads), IWM_LOG_LEVEL, IWM_ROOT\n"
               "under mpirun (or srun --mpi=pmix) each process is one rank: iwm.dist\n");
}

}  // namespace

int main(int argc, char** argv) {
  iwm::TuneAllocator();
  std::vector<std::string> exprs;
  std::string script;
  std::vector<std::string> script_args;
  bool force_repl = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      Usage(stdout);
      return 0;
    } else if (a == "--version" || a == "-v") {
      iwm::app::Host host(argv[0]);
      lua_getglobal(host.L(), "iwm");
      lua_getfield(host.L(), -1, "version");
      std::printf("iwm %s (%s)\n", lua_tostring(host.L(), -1), LUA_RELEASE);
      return 0;
    } else if (a == "-e") {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "iwm: -e needs an argument\n");
        Usage(stderr);
        return 2;
      }
      exprs.push_back(argv[++i]);
    } else if (a == "-i") {
      force_repl = true;
    } else if (a == "--") {
      if (i + 1 < argc) {
        script = argv[i + 1];
        for (int j = i + 2; j < argc; ++j) script_args.push_back(argv[j]);
      }
      break;
    } else if (a.size() > 1 && a[0] == '-') {
      std::fprintf(stderr, "iwm: unknown option '%s'\n", a.c_str());
      Usage(stderr);
      return 2;
    } else {
      script = a;
      for (int j = i + 1; j < argc; ++j) script_args.push_back(argv[j]);
      break;
    }
  }
  iwm::app::Host host(argv[0]);
  host.SetArgs(argv[0], script.empty() ? std::string(argv[0]) : script, script_args);
  for (const auto& e : exprs) {
    if (!host.RunString(e, "=(command line)")) {
      iwm::bind::AbortRanksOnError(1, host.error());
      std::fprintf(stderr, "iwm: %s\n", host.error().c_str());
      return 1;
    }
  }
  if (!script.empty()) {
    if (!host.RunFile(script, script_args)) {
      iwm::bind::AbortRanksOnError(1, host.error());
      std::fprintf(stderr, "iwm: %s\n", host.error().c_str());
      return 1;
    }
  }
  if (force_repl || (script.empty() && exprs.empty()))
    return iwm::app::RunRepl(host, isatty(STDIN_FILENO) != 0);
  return 0;
}
