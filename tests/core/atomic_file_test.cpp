#include "core/atomic_file.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <thread>

#include "core/error.h"

namespace iwm {
namespace {

std::string TmpDir(const std::string& name) {
  const std::string d = std::string(IWM_TEST_TMP) + "/atomic_" + name;
  std::filesystem::remove_all(d);
  MakeDirs(d);
  return d;
}

TEST(AtomicFile, WritesAndReplaces) {
  const std::string d = TmpDir("replace");
  const std::string p = d + "/sub/dir/file.bin";
  WriteFileAtomic(p, "first");
  EXPECT_EQ(ReadFile(p), "first");
  WriteFileAtomic(p, std::string(100000, 'x'));
  EXPECT_EQ(ReadFile(p), std::string(100000, 'x'));
  // No temporaries left after success.
  int entries = 0;
  for (auto& e : std::filesystem::directory_iterator(d + "/sub/dir")) entries += e.exists();
  EXPECT_EQ(entries, 1);
}

TEST(AtomicFile, SimulatedCrashMidWriteKeepsOldFile) {
  const std::string d = TmpDir("crash");
  const std::string p = d + "/ckpt";
  WriteFileAtomic(p, "old contents");
  SetAtomicWriteFailAfterForTest(5);
  EXPECT_THROW(WriteFileAtomic(p, "new contents that are longer"), Error);
  SetAtomicWriteFailAfterForTest(-1);
  EXPECT_EQ(ReadFile(p), "old contents");
}

TEST(AtomicFile, ErrorInBodyKeepsOldFileAndCleansUp) {
  const std::string d = TmpDir("body");
  const std::string p = d + "/f";
  WriteFileAtomic(p, "keep");
  EXPECT_THROW(WriteFileAtomicWith(p,
                                   [](const auto& append) {
                                     append("abc", 3);
                                     Fail("serialiser failed");
                                   }),
               Error);
  EXPECT_EQ(ReadFile(p), "keep");
  int entries = 0;
  for (auto& e : std::filesystem::directory_iterator(d)) entries += e.exists();
  EXPECT_EQ(entries, 1);
}

// A process killed (SIGKILL) while writing leaves the previous file intact.
TEST(AtomicFile, KilledWriterLeavesPreviousFile) {
  const std::string d = TmpDir("kill");
  const std::string p = d + "/big";
  const std::string old(4096, 'o');
  WriteFileAtomic(p, old);
  pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    std::string chunk(1 << 16, 'n');
    WriteFileAtomicWith(p, [&](const auto& append) {
      for (;;) {
        append(chunk.data(), chunk.size());
        usleep(1000);
      }
    });
    _exit(0);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFSIGNALED(status));
  EXPECT_EQ(ReadFile(p), old);
}

TEST(AtomicFile, ReadMissingFileNamesIt) {
  try {
    ReadFile("/nonexistent/dir/file.json");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/file.json"), std::string::npos);
  }
  EXPECT_FALSE(FileExists("/nonexistent/dir/file.json"));
}

}  // namespace
}  // namespace iwm
