// Directory commits: a folder of files (a checkpoint) replaced as a whole. A new version is
// written into "<dir>.tmp-<pid>" beside the old one, described by a manifest written last
// (manifest.json: every file it holds with its size and content hash), and switched in
// with one rename (renameat2 RENAME_EXCHANGE; where the file system lacks it, two renames
// through "<dir>.old-<pid>"). A crash at any moment leaves the old version or the new one
// loadable, never a mix: RecoverDirectory puts a parked old version back and removes the
// temporaries of dead processes; VerifyManifest catches a torn, truncated or bit-flipped
// file. Entries of the old folder that no save wrote (a user's notes, recipe.json) are
// carried into the new version (hard links). Not thread-safe for one dir; the process id
// keeps concurrent writers of different dirs apart.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace iwm {

// 64-bit content hash (not cryptographic): four independent multiply-rotate lanes over
// little-endian 8-byte words, mixed with the length at the end. Any change of one word
// changes its lane; streaming in any chunking gives the same digest.
class Hasher {
 public:
  void Update(const void* data, size_t n);
  uint64_t Digest() const;

 private:
  void Block(const uint8_t* p);
  uint64_t lane_[4] = {0x243F6A8885A308D3ull, 0x13198A2E03707344ull, 0xA4093822299F31D0ull,
                       0x082EFA98EC4E6C89ull};
  uint8_t pending_[32] = {};
  size_t npending_ = 0;
  uint64_t total_ = 0;
};
uint64_t HashBytes(const void* data, size_t n);
uint64_t HashFile(const std::string& path);  // throws naming the path
std::string HashHex(uint64_t h);             // 16 lower-case hex digits

struct CommitOptions {
  std::string who = "commit";  // the Lua-facing name that errors start with
  // Names in the old version never carried into the new one (besides those its manifest
  // lists, which a save owns): e.g. the files of a checkpoint from before manifests.
  std::vector<std::string> drop;
};

// Normalises a directory argument ("a/b/" -> "a/b", a symlink -> its target) and rejects
// what cannot be replaced as a whole: "", ".", "..", a root, a path whose parent is missing
// is created.
std::string CommitPath(const std::string& dir, const std::string& who);

// Writes a new version of dir: fill(tmp) writes its files into the empty folder tmp (plain
// files only; WriteFileAtomic is fine); then the manifest, the carried entries, and the
// switch. If fill throws, dir is untouched and tmp removed. An old folder holding a
// subfolder no save wrote is refused before fill runs (it cannot be carried as a link).
void CommitDirectory(const std::string& dir, const std::function<void(const std::string&)>& fill,
                     const CommitOptions& options);

// Repairs dir after a crash mid-commit: a parked "<dir>.old-<pid>" goes back if dir is
// missing, temporaries of processes that are gone are removed. Read-only folders with
// nothing to repair are fine; failures to remove litter only warn.
void RecoverDirectory(const std::string& dir);

// Checks dir/manifest.json: every file it lists exists with its size and hash. Returns
// false when dir has no manifest (folders written before manifests); throws iwm::Error
// "<who>: '<file>' ..." on any mismatch.
bool VerifyManifest(const std::string& dir, const std::string& who);

// Test hooks: CommitDirectory throws at step `step` of its sequence without cleaning up,
// as a crash there would leave it (1: after fill, 2: after the manifest, 3: after the
// old version was parked or exchanged, 4: after the new one is in place). 0 disables.
// SetCommitExchangeForTest(false) takes the two-rename path.
void SetCommitCrashForTest(int step);
void SetCommitExchangeForTest(bool use_exchange);

}  // namespace iwm
