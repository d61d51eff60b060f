// A one-line progress bar on stderr, drawn only on a terminal and only once the work has run
// for a second, so short renders and logs stay clean.
#pragma once

#include <chrono>
#include <string>

namespace raylab::cli {

class ProgressBar {
 public:
  ProgressBar(std::string label, bool enabled);
  // fraction in [0, 1]; `detail` is shown after the bar (e.g. the point being run).
  void update(double fraction, const std::string& detail = "");
  void finish();

 private:
  std::string label_;
  bool enabled_;
  bool drawn_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace raylab::cli
