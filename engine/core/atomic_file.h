// Atomic file writes: data goes to "<path>.tmp.<pid>.<n>" in the same directory, is
// flushed and fsync'ed, then renamed over <path>. A crash at any moment leaves either the
// old file or the new one, never a torn file. Reading helpers throw iwm::Error naming the
// path when the file is missing or unreadable.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace iwm {

// Writes bytes atomically. Creates missing parent directories. Temporaries of <path> left
// by processes that are gone (a kill mid-write) are removed first.
void WriteFileAtomic(const std::string& path, std::string_view bytes);

// Streams into a temporary file through `write(fd-like callback)`, then renames.
// The callback receives an append function; if it throws, the temporary is removed
// and <path> is untouched.
void WriteFileAtomicWith(
    const std::string& path,
    const std::function<void(const std::function<void(const void*, size_t)>&)>& body);

// Test hook: when set, WriteFileAtomic* throws after writing this many bytes of the
// temporary file (simulates a crash mid-write). -1 disables.
void SetAtomicWriteFailAfterForTest(int64_t bytes);

// True if a process with this id exists (kill(pid, 0)); the owner test for temporaries.
bool ProcessAlive(long pid);

std::string ReadFile(const std::string& path);
bool FileExists(const std::string& path);
void MakeDirs(const std::string& dir);

}  // namespace iwm
