#include "core/progress.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "core/error.h"
#include "core/log.h"

namespace iwm {

std::string FormatDuration(double s) {
  if (!std::isfinite(s) || s < 0) return "--:--";
  const long t = std::lround(s);
  char buf[32];
  if (t >= 3600)
    std::snprintf(buf, sizeof buf, "%ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
  else
    std::snprintf(buf, sizeof buf, "%ld:%02ld", t / 60, t % 60);
  return buf;
}

Progress::Progress(int64_t total, std::string label, bool force_tty)
    : total_(total),
      label_(std::move(label)),
      start_s_(ClockSeconds()),
      tty_(force_tty || isatty(STDERR_FILENO)) {
  IWM_CHECK(total >= 0, "iwm.progress: total must be >= 0 (got ", total, ")");
  if (const char* env = std::getenv("IWM_PROGRESS_SECONDS")) {
    char* end = nullptr;
    const double v = std::strtod(env, &end);
    if (end != env && v >= 0) log_every_s_ = v;
  }
  last_draw_s_ = start_s_;
}

Progress::~Progress() {
  if (!finished_) Finish();
}

double Progress::Rate() const {
  const double el = ClockSeconds() - start_s_;
  return el > 0 ? done_ / el : 0.0;
}

std::string Progress::Line() const {
  const double el = ClockSeconds() - start_s_;
  const double rate = Rate();
  char buf[256];
  const double pct = total_ > 0 ? 100.0 * done_ / total_ : 100.0;
  const double eta = rate > 0 ? (total_ - done_) / rate : NAN;
  std::snprintf(buf, sizeof buf, "%s  %lld/%lld  %5.1f%%  %.3g/s  elapsed %s  ETA %s",
                label_.c_str(), (long long)done_, (long long)total_, pct, rate,
                FormatDuration(el).c_str(), FormatDuration(eta).c_str());
  std::string line = buf;
  if (!status_.empty()) line += "  " + status_;
  return line;
}

void Progress::Update(int64_t done, const std::string& status) {
  done_ = done;
  if (!status.empty()) status_ = status;
  if (finished_) return;
  const double now = ClockSeconds();
  if (!tty_) {
    if (log_every_s_ <= 0 || now - last_draw_s_ < log_every_s_ || done_ >= total_) return;
    last_draw_s_ = now;
    std::fprintf(stderr, "%s\n", Line().c_str());
    std::fflush(stderr);
    return;
  }
  if (now - last_draw_s_ < 0.1 && done_ < total_) return;
  last_draw_s_ = now;
  std::fprintf(stderr, "\r\033[K%s", Line().c_str());
  std::fflush(stderr);
}

std::string Progress::Finish() {
  std::string line = Line();
  if (finished_) return line;
  finished_ = true;
  if (tty_)
    std::fprintf(stderr, "\r\033[K%s\n", line.c_str());
  else
    std::fprintf(stderr, "%s\n", line.c_str());
  std::fflush(stderr);
  return line;
}

}  // namespace iwm
