#include "core/atomic_file.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.h"

namespace iwm {
namespace {
std::atomic<int64_t> g_fail_after{-1};
std::atomic<uint64_t> g_counter{0};

std::string ParentDir(const std::string& path) {
  auto p = std::filesystem::path(path).parent_path();
  return p.empty() ? std::string(".") : p.string();
}

// Removes "<path>.tmp.<pid>.<n>" siblings whose process is gone.
void RemoveStaleTemporaries(const std::string& path, const std::string& dir) {
  const std::string prefix = std::filesystem::path(path).filename().string() + ".tmp.";
  std::error_code ec;
  for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string rest = name.substr(prefix.size());
    const size_t dot = rest.find('.');
    if (dot == 0 || dot == std::string::npos || dot > 9 ||
        rest.find_first_not_of("0123456789.") != std::string::npos)
      continue;
    const long pid = std::stol(rest.substr(0, dot));
    std::error_code rm;
    if (!ProcessAlive(pid)) std::filesystem::remove(it->path(), rm);
  }
}
}  // namespace

bool ProcessAlive(long pid) {
  if (pid <= 0) return false;
  return ::kill(pid_t(pid), 0) == 0 || errno == EPERM;
}

void SetAtomicWriteFailAfterForTest(int64_t bytes) { g_fail_after = bytes; }

void MakeDirs(const std::string& dir) {
  if (dir.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  IWM_CHECK(!ec, "mkdir: cannot create directory '", dir, "' (", ec.message(), ")");
}

void WriteFileAtomicWith(
    const std::string& path,
    const std::function<void(const std::function<void(const void*, size_t)>&)>& body) {
  IWM_CHECK(!path.empty(), "write: empty path");
  const std::string dir = ParentDir(path);
  MakeDirs(dir);
  RemoveStaleTemporaries(path, dir);
  const std::string tmp =
      path + ".tmp." + std::to_string(getpid()) + "." + std::to_string(g_counter++);
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  IWM_CHECK(fd >= 0, "write: cannot create '", tmp, "' (", std::strerror(errno), ")");
  int64_t written = 0;
  const int64_t fail_after = g_fail_after.load();
  auto append = [&](const void* data, size_t n) {
    const char* p = static_cast<const char*>(data);
    while (n > 0) {
      size_t chunk = n;
      if (fail_after >= 0) {
        if (written >= fail_after) Fail("write: simulated crash while writing '", path, "'");
        chunk = std::min<size_t>(chunk, static_cast<size_t>(fail_after - written));
        if (chunk == 0) Fail("write: simulated crash while writing '", path, "'");
      }
      ssize_t w = ::write(fd, p, chunk);
      if (w < 0 && errno == EINTR) continue;
      IWM_CHECK(w > 0, "write: cannot write '", tmp, "' (", std::strerror(errno), ")");
      p += w;
      n -= static_cast<size_t>(w);
      written += w;
    }
  };
  try {
    body(append);
    IWM_CHECK(::fsync(fd) == 0, "write: fsync failed on '", tmp, "' (", std::strerror(errno), ")");
  } catch (...) {
    ::close(fd);
    // A simulated crash leaves the temporary behind, as a real crash would; a normal
    // error cleans up.
    if (fail_after < 0) ::unlink(tmp.c_str());
    throw;
  }
  IWM_CHECK(::close(fd) == 0, "write: close failed on '", tmp, "' (", std::strerror(errno), ")");
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    Fail("write: cannot rename '", tmp, "' to '", path, "' (", std::strerror(err), ")");
  }
  // Make the rename itself durable.
  int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

void WriteFileAtomic(const std::string& path, std::string_view bytes) {
  WriteFileAtomicWith(path, [&](const auto& append) { append(bytes.data(), bytes.size()); });
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  IWM_CHECK(in.good(), "read: cannot open '", path, "' (", std::strerror(errno), ")");
  std::ostringstream ss;
  ss << in.rdbuf();
  IWM_CHECK(!in.bad(), "read: error while reading '", path, "'");
  return ss.str();
}

bool FileExists(const std::string& path) {
  std::error_code ec;
  return std::filesystem::exists(path, ec);
}

}  // namespace iwm
