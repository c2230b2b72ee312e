// Directory commits (core/dir_commit.h): a folder replaced as a whole. A crash at each step
// of the sequence (simulated, both switch paths) leaves the old or the new version whole,
// the manifest catches torn, truncated and flipped files, foreign files are carried, and
// temporaries of dead processes are removed.
#include "core/dir_commit.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>

#include "core/atomic_file.h"
#include "core/error.h"

namespace iwm {
namespace {
namespace fs = std::filesystem;

std::string Fresh(const std::string& name) {
  const std::string d = std::string(IWM_TEST_TMP) + "/commit_" + name;
  fs::remove_all(d);
  MakeDirs(d);
  return d;
}

// A version of a folder: files a.bin and b.json with the version's tag in them.
void Fill(const std::string& dir, const std::string& tag) {
  WriteFileAtomic(dir + "/a.bin", std::string(100000, 'a') + tag);
  WriteFileAtomic(dir + "/b.json", "{\"tag\": \"" + tag + "\"}");
}

std::string Tag(const std::string& dir) { return ReadFile(dir + "/b.json"); }

int Entries(const std::string& dir) {
  int n = 0;
  for (auto& e : fs::directory_iterator(dir)) n += e.exists() ? 1 : 0;
  return n;
}

std::string ExpectError(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected an iwm::Error";
  return "";
}

long DeadPid() {
  const pid_t p = fork();
  if (p == 0) _exit(0);
  waitpid(p, nullptr, 0);
  return p;
}

TEST(Hasher, StreamingAnyChunkingAndSensitivity) {
  std::string s(1000, '\0');
  for (size_t i = 0; i < s.size(); ++i) s[i] = char(i * 7 + 3);
  const uint64_t h = HashBytes(s.data(), s.size());
  for (size_t chunk : {1, 3, 31, 32, 33, 999}) {
    Hasher st;
    for (size_t i = 0; i < s.size(); i += chunk)
      st.Update(s.data() + i, std::min(chunk, s.size() - i));
    EXPECT_EQ(st.Digest(), h) << chunk;
  }
  for (size_t bit : {0, 7, 4000, 7999}) {
    std::string t = s;
    t[bit / 8] ^= char(1 << (bit % 8));
    EXPECT_NE(HashBytes(t.data(), t.size()), h) << bit;
  }
  EXPECT_NE(HashBytes(s.data(), s.size() - 1), h);
  EXPECT_NE(HashBytes((s + '\0').data(), s.size() + 1), h);  // zero padding is told apart
  EXPECT_EQ(HashHex(0x1234), "0000000000001234");
}

TEST(DirCommit, ReplacesWholeCarriesForeignFilesDropsOwned) {
  const std::string root = Fresh("replace"), d = root + "/ckpt";
  CommitDirectory(d,
                  [](const std::string& t) {
                    Fill(t, "v1");
                    WriteFileAtomic(t + "/extra", "x");
                  },
                  {});
  EXPECT_TRUE(VerifyManifest(d, "test"));
  WriteFileAtomic(d + "/notes.txt", "mine");  // a user's file: not in the manifest
  CommitDirectory(d, [](const std::string& t) { Fill(t, "v2"); }, {});
  EXPECT_NE(Tag(d).find("v2"), std::string::npos);
  EXPECT_EQ(ReadFile(d + "/notes.txt"), "mine");  // carried
  EXPECT_FALSE(FileExists(d + "/extra"));         // the old save's own file: dropped
  EXPECT_TRUE(VerifyManifest(d, "test"));
  EXPECT_EQ(Entries(root), 1);  // no temporaries beside it
  // A folder inside is refused before any work, and the checkpoint stays.
  MakeDirs(d + "/sub");
  bool filled = false;
  const std::string e = ExpectError([&] {
    CommitDirectory(d, [&](const std::string&) { filled = true; }, {"agent:save", {}});
  });
  EXPECT_NE(e.find("agent:save: '"), std::string::npos) << e;
  EXPECT_NE(e.find("holds a folder 'sub'"), std::string::npos) << e;
  EXPECT_FALSE(filled);
  EXPECT_NE(Tag(d).find("v2"), std::string::npos);
}

TEST(DirCommit, NamesThatCannotBeReplaced) {
  for (const char* bad : {"", ".", "..", "/", "a/.."}) {
    const std::string e = ExpectError([&] { CommitPath(bad, "agent:save"); });
    EXPECT_EQ(e.rfind("agent:save: ", 0), 0u) << bad << ": " << e;
  }
  EXPECT_EQ(CommitPath("a/b/", "x"), "a/b");
  EXPECT_EQ(CommitPath("./a//b", "x"), "a/b");
}

TEST(DirCommit, CrashAtEveryStepLeavesOneWholeVersion) {
  for (bool exchange : {true, false}) {
    for (int step = 1; step <= 4; ++step) {
      SCOPED_TRACE(std::string(exchange ? "exchange" : "two renames") + ", step " +
                   std::to_string(step));
      const std::string root = Fresh("crash"), d = root + "/ckpt";
      CommitDirectory(d, [](const std::string& t) { Fill(t, "old"); }, {});
      SetCommitExchangeForTest(exchange);
      SetCommitCrashForTest(step);
      EXPECT_THROW(CommitDirectory(d, [](const std::string& t) { Fill(t, "new"); }, {}), Error);
      SetCommitCrashForTest(0);
      SetCommitExchangeForTest(true);
      RecoverDirectory(d);  // what a load or the next save does first
      const bool is_new = step == 4 || (exchange && step == 3);
      EXPECT_NE(Tag(d).find(is_new ? "new" : "old"), std::string::npos) << Tag(d);
      EXPECT_TRUE(VerifyManifest(d, "test"));
      EXPECT_EQ(Entries(root), 1) << "temporaries left";
    }
  }
}

TEST(DirCommit, FailedFillKeepsOldAndCleansUp) {
  const std::string root = Fresh("fill"), d = root + "/ckpt";
  CommitDirectory(d, [](const std::string& t) { Fill(t, "old"); }, {});
  EXPECT_THROW(CommitDirectory(d,
                               [](const std::string& t) {
                                 Fill(t, "new");
                                 Fail("disk full");
                               },
                               {}),
               Error);
  EXPECT_NE(Tag(d).find("old"), std::string::npos);
  EXPECT_EQ(Entries(root), 1);
}

TEST(DirCommit, ManifestCatchesFlippedTruncatedAndMissingFiles) {
  const std::string d = Fresh("manifest") + "/ckpt";
  auto fresh = [&] { CommitDirectory(d, [](const std::string& t) { Fill(t, "v"); }, {}); };
  fresh();
  std::string bytes = ReadFile(d + "/a.bin");
  bytes[5000] ^= 0x10;
  WriteFileAtomic(d + "/a.bin", bytes);
  std::string e = ExpectError([&] { VerifyManifest(d, "iwm.agent.load"); });
  EXPECT_NE(e.find("iwm.agent.load: '" + d + "/a.bin' does not match its manifest hash"),
            std::string::npos)
      << e;
  fresh();
  bytes = ReadFile(d + "/a.bin");
  WriteFileAtomic(d + "/a.bin", bytes.substr(0, 10));
  e = ExpectError([&] { VerifyManifest(d, "iwm.agent.load"); });
  EXPECT_NE(e.find("has 10 bytes (expected"), std::string::npos) << e;
  fresh();
  fs::remove(d + "/b.json");
  e = ExpectError([&] { VerifyManifest(d, "iwm.agent.load"); });
  EXPECT_NE(e.find("b.json' is missing"), std::string::npos) << e;
  fs::remove(d + "/manifest.json");
  EXPECT_FALSE(VerifyManifest(d, "x"));  // folders from before manifests
}

TEST(DirCommit, TemporariesOfDeadProcessesAreRemoved) {
  const std::string root = Fresh("stale"), d = root + "/ckpt";
  CommitDirectory(d, [](const std::string& t) { Fill(t, "v"); }, {});
  const std::string dead = std::to_string(DeadPid());
  MakeDirs(d + ".tmp-" + dead);
  MakeDirs(d + ".old-" + dead);
  WriteFileAtomic(d + ".tmp-" + dead + "/a.bin", "partial");
  WriteFileAtomic(root + "/log.csv", "a");
  WriteFileAtomic(root + "/log.csv.tmp." + dead + ".3", "torn");  // a killed atomic write
  MakeDirs(root + "/ckpt.tmp-1");  // pid 1 is alive: not ours to remove
  RecoverDirectory(d);
  EXPECT_FALSE(fs::exists(d + ".tmp-" + dead));
  EXPECT_FALSE(fs::exists(d + ".old-" + dead));
  EXPECT_TRUE(fs::exists(root + "/ckpt.tmp-1"));
  WriteFileAtomic(root + "/log.csv", "b");
  EXPECT_FALSE(fs::exists(root + "/log.csv.tmp." + dead + ".3"));
  EXPECT_EQ(ReadFile(root + "/log.csv"), "b");
}

}  // namespace
}  // namespace iwm
