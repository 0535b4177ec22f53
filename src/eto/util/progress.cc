#include "eto/util/progress.h"

#include <fmt/format.h>
#include <unistd.h>

#include <cstdio>

namespace eto {

ProgressBar::ProgressBar(size_t total, std::string label)
    : total_(total),
      label_(std::move(label)),
      tty_(::isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_ - std::chrono::seconds(1)) {}

ProgressBar::~ProgressBar() { Finish(); }

void ProgressBar::Update(size_t done, const std::string& status) {
  if (finished_) return;
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double frac = total_ > 0 ? static_cast<double>(done) / total_ : 1.0;
  const double eta = done > 0 ? elapsed * (total_ - done) / done : 0.0;
  if (tty_) {
    if (done < total_ && now - last_draw_ < std::chrono::milliseconds(100)) return;
    last_draw_ = now;
    constexpr int kWidth = 30;
    const int filled = static_cast<int>(frac * kWidth);
    std::string bar(filled, '#');
    bar.resize(kWidth, '.');
    std::fprintf(stderr, "\r%s [%s] %zu/%zu %s ETA %s %s\x1b[K", label_.c_str(), bar.c_str(), done,
                 total_, FormatDuration(elapsed).c_str(), FormatDuration(eta).c_str(),
                 status.c_str());
  } else {
    const int decile = static_cast<int>(frac * 10);
    if (decile == last_decile_) return;
    last_decile_ = decile;
    std::fprintf(stderr, "%s %zu/%zu (%d%%) %s ETA %s %s\n", label_.c_str(), done, total_,
                 decile * 10, FormatDuration(elapsed).c_str(), FormatDuration(eta).c_str(),
                 status.c_str());
  }
  std::fflush(stderr);
}

void ProgressBar::Finish() {
  if (finished_) return;
  finished_ = true;
  if (tty_) std::fprintf(stderr, "\n");
}

std::string FormatDuration(double s) {
  if (s >= 3600)
    return fmt::format("{}h{:02d}m", static_cast<int>(s / 3600), static_cast<int>(s / 60) % 60);
  if (s >= 60) return fmt::format("{}m{:02d}s", static_cast<int>(s / 60), static_cast<int>(s) % 60);
  return fmt::format("{:.1f}s", s);
}

}  // namespace eto
