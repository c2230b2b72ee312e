// Drives the iwm executable: the REPL through a pseudo-terminal (libedit active) and
// through a pipe, scripts with errors, -e, --help and --version.
#include <gtest/gtest.h>
#include <poll.h>
#include <pty.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

namespace {

struct Result {
  int status;
  std::string out;
};

// Runs a shell command, returns exit status and combined output.
Result Shell(const std::string& cmd) {
  Result r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  r.status = pclose(p);
  r.status = WIFEXITED(r.status) ? WEXITSTATUS(r.status) : -1;
  return r;
}

class Pty {
 public:
  Pty() {
    pid_ = forkpty(&fd_, nullptr, nullptr, nullptr);
    if (pid_ == 0) {
      setenv("HOME", IWM_TEST_TMP, 1);
      setenv("TERM", "dumb", 1);
      execl(IWM_EXE, IWM_EXE, (char*)nullptr);
      _exit(127);
    }
  }
  ~Pty() {
    if (pid_ > 0 && !exited_) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    close(fd_);
  }
  // Waits briefly first: libedit prints the prompt, then sets up the terminal and drops
  // input that arrived in between.
  void Send(const std::string& s) {
    usleep(30000);
    ASSERT_EQ(write(fd_, s.data(), s.size()), (ssize_t)s.size());
  }
  // Reads until `needle` appears in the output since the last call (or timeout).
  bool Expect(const std::string& needle, double timeout_s = 10) {
    const auto t0 = std::chrono::steady_clock::now();
    for (;;) {
      const auto pos = buf_.find(needle);
      if (pos != std::string::npos) {
        seen_ += buf_.substr(0, pos + needle.size());
        buf_.erase(0, pos + needle.size());
        return true;
      }
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (el > timeout_s) return false;
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 100) > 0) {
        char c[1024];
        const ssize_t n = read(fd_, c, sizeof c);
        if (n <= 0) return buf_.find(needle) != std::string::npos;
        buf_.append(c, n);
      }
    }
  }
  int Wait(double timeout_s = 10) {
    const auto t0 = std::chrono::steady_clock::now();
    int status = 0;
    while (waitpid(pid_, &status, WNOHANG) == 0) {
      char c[256];
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 50) > 0 && read(fd_, c, sizeof c) <= 0) usleep(10000);
      if (resend_eof_ && ++polls_ % 10 == 0) Send("\x04");
      if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > timeout_s)
        return -1;
    }
    exited_ = true;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -2;
  }
  std::string pending() const { return buf_; }
  // While waiting, type Ctrl-D again every half second (a flushed keystroke is retyped).
  void ResendEofWhileWaiting() { resend_eof_ = true; }

 private:
  int fd_ = -1;
  pid_t pid_ = -1;
  bool exited_ = false;
  bool resend_eof_ = false;
  int polls_ = 0;
  std::string buf_, seen_;
};

TEST(Repl, InteractiveSessionThroughPty) {
  // Every line is typed at a prompt, as a person does: libedit flushes input typed before
  // it has set up the terminal.
  Pty t;
  ASSERT_TRUE(t.Expect("> ")) << t.pending();
  t.Send("x = 1\n");
  ASSERT_TRUE(t.Expect("> "));
  t.Send("x + 1\n");
  ASSERT_TRUE(t.Expect("\n2\r\n")) << t.pending();
  ASSERT_TRUE(t.Expect("> "));
  t.Send("=x * 10\n");
  ASSERT_TRUE(t.Expect("10\r\n")) << t.pending();
  ASSERT_TRUE(t.Expect("> "));
  t.Send("function f(a)\n");
  ASSERT_TRUE(t.Expect(">> ")) << "multi-line prompt: " << t.pending();
  t.Send("  return a * 21\n");
  ASSERT_TRUE(t.Expect(">> "));
  t.Send("end\n");
  ASSERT_TRUE(t.Expect("> "));
  t.Send("f(2)\n");
  ASSERT_TRUE(t.Expect("42")) << t.pending();
  ASSERT_TRUE(t.Expect("> "));
  t.Send("error('boom')\n");
  ASSERT_TRUE(t.Expect("boom")) << t.pending();
  ASSERT_TRUE(t.Expect("stack traceback")) << t.pending();
  ASSERT_TRUE(t.Expect("> "));
  t.Send("print('still' .. ' alive')\n");
  ASSERT_TRUE(t.Expect("still alive")) << t.pending();
  ASSERT_TRUE(t.Expect("> ")) << t.pending();
  t.Send("\x04");  // Ctrl-D
  t.ResendEofWhileWaiting();
  EXPECT_EQ(t.Wait(), 0);
}

TEST(Repl, TabCompletesNamesAndHelpPrintsSignatures) {
  // Tab goes through libedit's completion hook to iwm.complete: a unique match is completed
  // in the line, so the expression evaluates the completed name (nil if it was not).
  const bool have_sim =
      Shell(std::string(IWM_EXE) + " -e 'print(iwm.sim ~= nil)'").out.find("true") !=
      std::string::npos;
  Pty t;
  ASSERT_TRUE(t.Expect("> ")) << t.pending();
  t.Send("type(iwm.prog");
  t.Send("\t");
  t.Send(")\n");
  ASSERT_TRUE(t.Expect("\"function\"")) << "Tab did not complete iwm.progress: " << t.pending();
  ASSERT_TRUE(t.Expect("> "));
  t.Send("P = iwm.progress{total = 3}\n");
  ASSERT_TRUE(t.Expect("> "));
  t.Send("P:lin");  // a method, through the userdata's metatable: P:line()
  t.Send("\t");
  t.Send("()\n");
  ASSERT_TRUE(t.Expect("0/3")) << "Tab did not complete P:line: " << t.pending();
  ASSERT_TRUE(t.Expect("> "));
  if (have_sim) {
    t.Send("iwm.sim.po");
    t.Send("\t");
    t.Send(" == iwm.sim.pool\n");
    ASSERT_TRUE(t.Expect("true")) << "Tab did not complete iwm.sim.pool: " << t.pending();
    ASSERT_TRUE(t.Expect("> "));
    t.Send("help(iwm.sim.pool)\n");
    ASSERT_TRUE(t.Expect("iwm.sim.pool{assemblies=, scene=, seed=, demos=}")) << t.pending();
    ASSERT_TRUE(t.Expect("> "));
  }
  t.Send("help \"iwm.progress\"\n");
  ASSERT_TRUE(t.Expect("iwm.progress{total=, label=, force_tty=}")) << t.pending();
  ASSERT_TRUE(t.Expect("> "));
  t.Send("help()\n");
  ASSERT_TRUE(t.Expect("iwm.train")) << "help() lists the modules: " << t.pending();
  ASSERT_TRUE(t.Expect("> "));
  t.Send("\x04");
  t.ResendEofWhileWaiting();
  EXPECT_EQ(t.Wait(), 0);
}

TEST(Repl, PipedInput) {
  const Result r = Shell(std::string("printf 'x = 1\\nx + 1\\nfunction g()\\n return 7\\nend\\n"
                                     "g()\\nerror(\"boom\")\\nprint(\"after\")\\n' | ") +
                         IWM_EXE);
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("2\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("7\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("boom"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("after"), std::string::npos) << r.out;
}

TEST(Cli, VersionHelpAndE) {
  Result r = Shell(std::string(IWM_EXE) + " -e 'print(iwm.version)'");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("0."), std::string::npos) << r.out;
  r = Shell(std::string(IWM_EXE) + " --version");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("iwm "), std::string::npos);
  r = Shell(std::string(IWM_EXE) + " --help");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("usage: iwm"), std::string::npos);
  r = Shell(std::string(IWM_EXE) + " --bogus");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.out.find("unknown option"), std::string::npos);
  r = Shell(std::string(IWM_EXE) + " -e 'error(\"bad\")'");
  EXPECT_EQ(r.status, 1);
}

TEST(Cli, ScriptErrorNamesFileAndLine) {
  const std::string dir = IWM_TEST_TMP;
  FILE* f = fopen((dir + "/failing_script.lua").c_str(), "w");
  fputs("local x = 1\nlocal function inner()\n  error('deliberate failure')\nend\ninner()\n", f);
  fclose(f);
  const Result r = Shell(std::string(IWM_EXE) + " " + dir + "/failing_script.lua");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("failing_script.lua:3: deliberate failure"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("stack traceback"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("failing_script.lua:5"), std::string::npos) << r.out;
}

TEST(Cli, ArgTableAsInLua) {
  const std::string dir = IWM_TEST_TMP;
  FILE* f = fopen((dir + "/args.lua").c_str(), "w");
  fputs("print(#arg, arg[1], arg[2], select('#', ...), arg[0]:match('args.lua') ~= nil)\n", f);
  fclose(f);
  const Result r = Shell(std::string(IWM_EXE) + " " + dir + "/args.lua alpha beta");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("2\talpha\tbeta\t2\ttrue"), std::string::npos) << r.out;
}

TEST(Cli, PackagePathFindsProjectLuaFromAnyDirectory) {
  const Result r = Shell(std::string("cd / && ") + IWM_EXE +
                         " -e 'local T = require(\"iwm.test\"); print(type(T.case))'");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("function"), std::string::npos) << r.out;
}

}  // namespace
