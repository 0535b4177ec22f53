// A progress bar on stderr: redrawn in place on a terminal, a line every 10% otherwise.
#pragma once

#include <chrono>
#include <string>

namespace eto {

class ProgressBar {
 public:
  ProgressBar(size_t total, std::string label);
  ~ProgressBar();
  // Marks `done` items finished; `status` is shown after the bar (e.g. a loss).
  void Update(size_t done, const std::string& status = "");
  // Ends the bar with a newline (called by the destructor if not before).
  void Finish();

 private:
  size_t total_;
  std::string label_;
  bool tty_;
  bool finished_ = false;
  int last_decile_ = -1;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

// Formats seconds as "1h02m", "3m05s" or "12.3s".
std::string FormatDuration(double seconds);

}  // namespace eto
