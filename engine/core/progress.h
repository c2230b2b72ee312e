// Progress: a terminal progress line "label  123/1000  12.3%  45.6/s  ETA 0:19".
// On a terminal the line is redrawn in place at most 10 times a second. When stderr is not a
// terminal (a log file, CI) it prints the line as a log line every 30 s (IWM_PROGRESS_SECONDS
// overrides; 0 = quiet until the end) and Finish() prints the summary line. Main thread only.
#pragma once

#include <cstdint>
#include <string>

namespace iwm {

class Progress {
 public:
  Progress(int64_t total, std::string label, bool force_tty = false);
  ~Progress();
  // Sets the count (absolute) and an optional status text shown at the end of the line.
  void Update(int64_t done, const std::string& status = "");
  void Advance(int64_t n = 1, const std::string& status = "") { Update(done_ + n, status); }
  // Prints the final line (idempotent). Returns it.
  std::string Finish();
  // The line for the current state (what would be drawn).
  std::string Line() const;
  int64_t done() const { return done_; }
  int64_t total() const { return total_; }
  double Rate() const;

 private:
  int64_t total_, done_ = 0;
  std::string label_, status_;
  double start_s_, last_draw_s_ = -1.0, log_every_s_ = 30.0;
  bool tty_, finished_ = false;
};

std::string FormatDuration(double seconds);

}  // namespace iwm
