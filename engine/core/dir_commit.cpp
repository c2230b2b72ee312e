#include "core/dir_commit.h"

#include <fcntl.h>
#include <stdio.h>  // renameat2, RENAME_EXCHANGE (glibc >= 2.28)
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <set>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json.h"
#include "core/log.h"

namespace iwm {
namespace fs = std::filesystem;

namespace {
constexpr uint64_t kMul1 = 0x9E3779B97F4A7C15ull, kMul2 = 0xC2B2AE3D27D4EB4Full;
constexpr const char* kManifest = "manifest.json";
constexpr const char* kManifestFormat = "insertionwm.manifest";
int g_crash_step = 0;
bool g_exchange = true;

// (64 - r) & 63: a shift by 64 (r = 0, lane 0 of Digest) is undefined (UBSan found it); this
// is the same value, x, that the rotate instruction gave, so digests are unchanged.
uint64_t Rotl(uint64_t x, int r) { return (x << r) | (x >> ((64 - r) & 63)); }
uint64_t Load64(const uint8_t* p) {  // little-endian words, whatever the host
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= uint64_t(p[i]) << (8 * i);
  return v;
}
uint64_t Mix(uint64_t x) {
  x ^= x >> 33;
  x *= kMul2;
  x ^= x >> 29;
  x *= kMul1;
  return x ^ (x >> 32);
}

void CrashPoint(int step) {
  if (g_crash_step == step) Fail("commit: simulated crash at step ", step);
}

std::string ParentOf(const std::string& dir) {
  const fs::path p = fs::path(dir).parent_path();
  return p.empty() ? std::string(".") : p.string();
}

void FsyncDir(const std::string& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

// "<base>.tmp-<pid>" / "<base>.old-<pid>" -> pid, else -1.
long TemporaryPid(const std::string& name, const std::string& base, const char* kind) {
  const std::string prefix = base + kind;
  if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) return -1;
  const std::string rest = name.substr(prefix.size());
  if (rest.size() > 9 || !std::all_of(rest.begin(), rest.end(), ::isdigit)) return -1;
  return std::stol(rest);
}

bool StaleOwner(long pid) { return pid == long(::getpid()) || !ProcessAlive(pid); }

void RemoveTree(const std::string& path) {
  std::error_code ec;
  fs::remove_all(path, ec);
  if (ec) LogWarn("commit: cannot remove '", path, "' (", ec.message(), ")");
}

bool ValidName(const std::string& n) {
  return !n.empty() && n != "." && n != ".." && n.find('/') == std::string::npos;
}

// Names the manifest of dir lists (empty without one, or with an unreadable one).
std::set<std::string> ManifestNames(const std::string& dir) {
  std::set<std::string> names;
  try {
    const Json m = ReadJsonFile(dir + "/" + kManifest);
    if (m.is_object() && m.contains("files") && m["files"].is_object())
      for (auto it = m["files"].begin(); it != m["files"].end(); ++it) names.insert(it.key());
  } catch (const Error&) {
  }
  return names;
}

// The entries of the old version that the new one inherits.
std::vector<std::string> CarriedEntries(const std::string& dir, const CommitOptions& o) {
  std::set<std::string> owned = ManifestNames(dir);
  owned.insert(o.drop.begin(), o.drop.end());
  owned.insert(kManifest);
  std::vector<std::string> carry;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (owned.count(name) || name.find(".tmp.") != std::string::npos) continue;  // litter
    std::error_code ec;
    IWM_CHECK(e.is_symlink(ec) || !e.is_directory(ec), o.who, ": '", dir, "' holds a folder '",
              name,
              "' that is not part of a checkpoint (expected a checkpoint folder or a "
              "new one; move the folder away first)");
    carry.push_back(name);
  }
  return carry;
}

void Carry(const std::string& src, const std::string& dst, const std::string& who) {
  std::error_code ec;
  if (fs::is_symlink(src, ec)) {
    fs::copy_symlink(src, dst, ec);
  } else if (::link(src.c_str(), dst.c_str()) != 0) {
    fs::copy_file(src, dst, ec);
  }
  IWM_CHECK(!ec, who, ": cannot carry '", src, "' into the new version (", ec.message(), ")");
}

void WriteManifest(const std::string& tmp) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(tmp))
    if (e.is_regular_file()) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  Json files = Json::object();
  for (const auto& n : names) {
    const std::string p = tmp + "/" + n;
    files[n] = {{"bytes", uint64_t(fs::file_size(p))}, {"hash", HashHex(HashFile(p))}};
  }
  WriteJsonFile(tmp + "/" + kManifest,
                {{"format", kManifestFormat}, {"version", 1}, {"files", files}});
}

// Puts tmp in dir's place; the old version (if any) is removed afterwards.
void Switch(const std::string& dir, const std::string& tmp, bool had_old, const std::string& who) {
  const std::string parent = ParentOf(dir);
  if (!had_old) {
    if (::rename(tmp.c_str(), dir.c_str()) != 0) {
      const int err = errno;
      RemoveTree(tmp);
      Fail(who, ": cannot rename '", tmp, "' to '", dir, "' (", std::strerror(err), ")");
    }
    FsyncDir(parent);
    return;
  }
  if (g_exchange &&
      ::renameat2(AT_FDCWD, tmp.c_str(), AT_FDCWD, dir.c_str(), RENAME_EXCHANGE) == 0) {
    FsyncDir(parent);
    CrashPoint(3);  // tmp holds the old version now
    CrashPoint(4);
    RemoveTree(tmp);
    return;
  }
  // No atomic exchange here (EINVAL / ENOSYS on some file systems): park the old version.
  const std::string old = dir + ".old-" + std::to_string(::getpid());
  if (::rename(dir.c_str(), old.c_str()) != 0) {
    const int err = errno;
    RemoveTree(tmp);
    Fail(who, ": cannot rename '", dir, "' to '", old, "' (", std::strerror(err), ")");
  }
  CrashPoint(3);
  if (::rename(tmp.c_str(), dir.c_str()) != 0) {
    const int err = errno;
    ::rename(old.c_str(), dir.c_str());
    RemoveTree(tmp);
    Fail(who, ": cannot rename '", tmp, "' to '", dir, "' (", std::strerror(err), ")");
  }
  FsyncDir(parent);
  CrashPoint(4);
  RemoveTree(old);
}
}  // namespace

void SetCommitCrashForTest(int step) { g_crash_step = step; }
void SetCommitExchangeForTest(bool use_exchange) { g_exchange = use_exchange; }

// ---------------- hashing ----------------
void Hasher::Block(const uint8_t* p) {
  for (int k = 0; k < 4; ++k) lane_[k] = Rotl((lane_[k] ^ Load64(p + 8 * k)) * kMul1, 31) * kMul2;
}

void Hasher::Update(const void* data, size_t n) {
  const uint8_t* p = static_cast<const uint8_t*>(data);
  total_ += n;
  if (npending_ > 0) {
    const size_t take = std::min(n, sizeof pending_ - npending_);
    std::memcpy(pending_ + npending_, p, take);
    npending_ += take;
    p += take;
    n -= take;
    if (npending_ < sizeof pending_) return;
    Block(pending_);
    npending_ = 0;
  }
  for (; n >= 32; p += 32, n -= 32) Block(p);
  std::memcpy(pending_, p, n);
  npending_ = n;
}

uint64_t Hasher::Digest() const {
  Hasher h = *this;
  if (h.npending_ > 0) {  // zero padding; the length below tells padded inputs apart
    uint8_t tail[32] = {};
    std::memcpy(tail, h.pending_, h.npending_);
    h.Block(tail);
  }
  uint64_t d = Mix(total_ ^ kMul2);
  for (int k = 0; k < 4; ++k) d = Mix(d ^ Rotl(h.lane_[k], 17 * k));
  return d;
}

uint64_t HashBytes(const void* data, size_t n) {
  Hasher h;
  h.Update(data, n);
  return h.Digest();
}

uint64_t HashFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  IWM_CHECK(fd >= 0, "read: cannot open '", path, "' (", std::strerror(errno), ")");
  std::vector<char> buf(1 << 20);
  Hasher h;
  for (;;) {
    const ssize_t r = ::read(fd, buf.data(), buf.size());
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) {
      const int err = errno;
      ::close(fd);
      Fail("read: error while reading '", path, "' (", std::strerror(err), ")");
    }
    if (r == 0) break;
    h.Update(buf.data(), size_t(r));
  }
  ::close(fd);
  return h.Digest();
}

std::string HashHex(uint64_t h) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

// ---------------- commits ----------------
std::string CommitPath(const std::string& dir, const std::string& who) {
  IWM_CHECK(!dir.empty(), who, ": empty folder name (expected a path)");
  fs::path p = fs::path(dir).lexically_normal();
  if (!p.has_filename() && p.has_relative_path()) p = p.parent_path();
  const std::string name = p.filename().string();
  IWM_CHECK(ValidName(name), who, ": '", dir,
            "' cannot be replaced as a whole (expected a path that ends in a folder name)");
  std::error_code ec;
  if (fs::is_symlink(p, ec)) {
    const fs::path target = fs::canonical(p, ec);
    IWM_CHECK(!ec, who, ": '", dir, "' is a dangling symbolic link");
    return CommitPath(target.string(), who);
  }
  return p.string();
}

void CommitDirectory(const std::string& dir_arg,
                     const std::function<void(const std::string&)>& fill, const CommitOptions& o) {
  const std::string dir = CommitPath(dir_arg, o.who);
  std::error_code ec;
  fs::create_directories(ParentOf(dir), ec);
  IWM_CHECK(!ec, o.who, ": cannot create folder '", ParentOf(dir), "' (", ec.message(), ")");
  RecoverDirectory(dir);
  const bool had_old = fs::is_directory(dir, ec);
  IWM_CHECK(had_old || !fs::exists(dir, ec), o.who, ": '", dir, "' exists and is not a folder");
  const std::vector<std::string> carry =
      had_old ? CarriedEntries(dir, o) : std::vector<std::string>{};
  const std::string tmp = dir + ".tmp-" + std::to_string(::getpid());
  fs::remove_all(tmp, ec);
  fs::create_directory(tmp, ec);
  IWM_CHECK(!ec, o.who, ": cannot create folder '", tmp, "' (", ec.message(), ")");
  try {
    fill(tmp);
    CrashPoint(1);
    WriteManifest(tmp);
    CrashPoint(2);
    for (const auto& n : carry)
      if (!fs::exists(tmp + "/" + n, ec)) Carry(dir + "/" + n, tmp + "/" + n, o.who);
    FsyncDir(tmp);
  } catch (...) {
    if (g_crash_step == 0) RemoveTree(tmp);  // a simulated crash leaves it, as a real one would
    throw;
  }
  Switch(dir, tmp, had_old, o.who);
}

void RecoverDirectory(const std::string& dir_arg) {
  std::string dir;
  try {
    dir = CommitPath(dir_arg, "commit");
  } catch (const Error&) {
    return;  // nothing a commit could have left
  }
  const std::string parent = ParentOf(dir), base = fs::path(dir).filename().string();
  std::error_code ec;
  std::vector<std::pair<fs::file_time_type, std::string>> olds;
  std::vector<std::string> tmps;
  for (fs::directory_iterator it(parent, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const long tmp_pid = TemporaryPid(name, base, ".tmp-");
    const long old_pid = TemporaryPid(name, base, ".old-");
    if (tmp_pid >= 0 && StaleOwner(tmp_pid)) tmps.push_back(it->path().string());
    if (old_pid >= 0 && StaleOwner(old_pid))
      olds.push_back({fs::last_write_time(it->path(), ec), it->path().string()});
  }
  // A crash between parking the old version and moving the new one in: the old one returns.
  std::sort(olds.begin(), olds.end());
  if (!olds.empty() && !fs::exists(dir, ec)) {
    if (::rename(olds.back().second.c_str(), dir.c_str()) == 0) {
      LogWarn("commit: '", dir, "' restored from '", olds.back().second,
              "' (a save was interrupted)");
      FsyncDir(parent);
      olds.pop_back();
    } else {
      LogWarn("commit: cannot restore '", dir, "' from '", olds.back().second, "' (",
              std::strerror(errno), ")");
    }
  }
  for (const auto& o : olds) RemoveTree(o.second);
  for (const auto& t : tmps) RemoveTree(t);
}

bool VerifyManifest(const std::string& dir, const std::string& who) {
  const std::string path = dir + "/" + kManifest;
  if (!FileExists(path)) return false;
  const Json m = ReadJsonFile(path);
  IWM_CHECK(m.is_object() && m.value("format", "") == kManifestFormat && m.contains("files") &&
                m["files"].is_object(),
            who, ": '", path, "' is not a manifest (expected format ", kManifestFormat,
            " and an object 'files')");
  for (auto it = m["files"].begin(); it != m["files"].end(); ++it) {
    const std::string& name = it.key();
    const Json& e = it.value();
    IWM_CHECK(ValidName(name) && e.is_object() && e.contains("bytes") &&
                  e["bytes"].is_number_unsigned() && e.contains("hash") && e["hash"].is_string(),
              who, ": '", path, "' entry '", name,
              "' is malformed (expected a file name with unsigned 'bytes' and string 'hash')");
    const std::string file = dir + "/" + name;
    std::error_code ec;
    IWM_CHECK(fs::is_regular_file(file, ec), who, ": '", file,
              "' is missing (the manifest lists it: the checkpoint is incomplete)");
    const uint64_t bytes = fs::file_size(file, ec), want = e["bytes"].get<uint64_t>();
    IWM_CHECK(bytes == want, who, ": '", file, "' has ", bytes, " bytes (expected ", want,
              " from the manifest: the file is truncated or was replaced)");
    const std::string hash = HashHex(HashFile(file));
    IWM_CHECK(hash == e["hash"].get<std::string>(), who, ": '", file,
              "' does not match its manifest hash (got ", hash, ", expected ",
              e["hash"].get<std::string>(), "): the file is corrupt");
  }
  return true;
}

}  // namespace iwm
