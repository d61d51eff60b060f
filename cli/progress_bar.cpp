#include "cli/progress_bar.h"

#include <cstdio>

namespace raylab::cli {

ProgressBar::ProgressBar(std::string label, bool enabled)
    : label_(std::move(label)), enabled_(enabled), start_(std::chrono::steady_clock::now()) {}

void ProgressBar::update(double fraction, const std::string& detail) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  if (elapsed < 1.0 || std::chrono::duration<double>(now - last_draw_).count() < 0.1) return;
  last_draw_ = now;
  drawn_ = true;
  fraction = fraction < 0 ? 0 : (fraction > 1 ? 1 : fraction);
  constexpr int kWidth = 30;
  const int filled = int(fraction * kWidth + 0.5);
  const double eta = fraction > 0 ? elapsed * (1 - fraction) / fraction : 0;
  std::fprintf(stderr, "\r%s [%.*s%*s] %5.1f%%  %.0fs elapsed, ETA %.0fs %s\033[K", label_.c_str(),
               filled, "##############################", kWidth - filled, "", fraction * 100,
               elapsed, eta, detail.c_str());
  std::fflush(stderr);
}

void ProgressBar::finish() {
  if (enabled_ && drawn_) std::fprintf(stderr, "\r\033[K");
  drawn_ = false;
}

}  // namespace raylab::cli
