// Logging to stderr with a level and elapsed wall time: "[  12.3s] warn: message".
// Thread-safe (one mutex around each line). IWM_LOG_LEVEL=debug|info|warn|error|off.
#pragma once

#include <string>

#include "core/error.h"

namespace iwm {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarn = 2, kError = 3, kOff = 4 };

void Log(LogLevel level, const std::string& message);
void SetLogLevel(LogLevel level);
LogLevel GetLogLevel();
LogLevel LogLevelFromName(const std::string& name);

template <class... Args>
void LogInfo(Args&&... a) {
  Log(LogLevel::kInfo, detail::Concat(std::forward<Args>(a)...));
}
template <class... Args>
void LogWarn(Args&&... a) {
  Log(LogLevel::kWarn, detail::Concat(std::forward<Args>(a)...));
}
template <class... Args>
void LogError(Args&&... a) {
  Log(LogLevel::kError, detail::Concat(std::forward<Args>(a)...));
}

// Seconds since the process started (monotonic clock).
double ClockSeconds();

// Raises glibc's heap trim and mmap thresholds so large freed blocks stay mapped: on
// these VMs a first-touch page fault costs ~12 us (native-stack.md sections 9 and 13).
// Called once from main; safe to call again.
void TuneAllocator();

}  // namespace iwm
