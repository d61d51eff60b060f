// Wall-clock milliseconds since a steady_clock time point: the host code's one timer helper
// (build times, point and run durations, the metrics pass).
#pragma once

#include <chrono>

namespace raylab {

inline double ms_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

}  // namespace raylab
