#include "core/log.h"

#include <malloc.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <mutex>

namespace iwm {
namespace {
const auto kStart = std::chrono::steady_clock::now();
std::mutex g_log_mu;

LogLevel InitialLevel() {
  if (const char* env = std::getenv("IWM_LOG_LEVEL")) {
    try {
      return LogLevelFromName(env);
    } catch (const Error&) {
    }
  }
  return LogLevel::kInfo;
}
std::atomic<LogLevel> g_level{InitialLevel()};
}  // namespace

double ClockSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - kStart).count();
}

LogLevel LogLevelFromName(const std::string& name) {
  if (name == "debug") return LogLevel::kDebug;
  if (name == "info") return LogLevel::kInfo;
  if (name == "warn") return LogLevel::kWarn;
  if (name == "error") return LogLevel::kError;
  if (name == "off") return LogLevel::kOff;
  Fail("log level: unknown level (got '", name, "', expected debug, info, warn, error or off)");
}

void SetLogLevel(LogLevel level) { g_level = level; }
LogLevel GetLogLevel() { return g_level; }

void Log(LogLevel level, const std::string& message) {
  if (level < g_level.load() || level == LogLevel::kOff) return;
  static const char* kNames[] = {"debug", "info", "warn", "error"};
  std::lock_guard<std::mutex> lock(g_log_mu);
  std::fprintf(stderr, "[%7.1fs] %s: %s\n", ClockSeconds(), kNames[static_cast<int>(level)],
               message.c_str());
  std::fflush(stderr);
}

void TuneAllocator() {
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TOP_PAD, 64 << 20);
}

}  // namespace iwm
