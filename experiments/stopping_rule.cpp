#include "experiments/stopping_rule.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <stdexcept>

namespace raylab {

SampleStats compute_stats(const std::vector<double>& samples) {
  if (samples.empty()) throw std::invalid_argument("compute_stats: no samples");
  SampleStats s;
  std::vector<double> sorted = samples;
  std::sort(sorted.begin(), sorted.end());
  size_t n = sorted.size();
  s.min = sorted.front();
  s.max = sorted.back();
  s.median = n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
  s.mean = std::accumulate(sorted.begin(), sorted.end(), 0.0) / double(n);
  if (n > 1) {
    double sum_sq = 0;
    for (double v : sorted) sum_sq += (v - s.mean) * (v - s.mean);
    s.stddev = std::sqrt(sum_sq / double(n - 1));
  }
  s.rel_noise = s.mean > 0 ? s.stddev / s.mean : 0;
  return s;
}

static std::string seconds(double s) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g s", s);
  return text;
}

static std::string percent(double fraction) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.1f%%", fraction * 100);
  return text;
}

StopDecision should_stop(const StoppingRule& rule, const std::vector<double>& samples_ms,
                         double elapsed_s, double next_run_s) {
  const int runs = int(samples_ms.size());
  if (runs >= rule.max_runs) return {true, false, "max runs reached"};
  double measured_s = std::accumulate(samples_ms.begin(), samples_ms.end(), 0.0) / 1000;
  double noise = runs > 0 ? compute_stats(samples_ms).rel_noise : 0;
  if (runs >= rule.min_runs && measured_s >= rule.min_time_s && noise <= rule.target_rel_noise)
    return {true, false, "target noise reached"};
  // Stop before a run that would end past the limit, not after it.
  if (elapsed_s + next_run_s > rule.max_time_s) {
    if (runs < rule.min_runs)
      return {true, true,
              "timeout: " + std::to_string(runs) + " of " + std::to_string(rule.min_runs) +
                  " minimum runs fit in the time limit of " + seconds(rule.max_time_s)};
    if (measured_s < rule.min_time_s)
      return {true, false, "time limit reached (min_time_s not reached)"};
    return {true, false,
            "time limit reached (noise " + percent(noise) + " above target " +
                percent(rule.target_rel_noise) + ")"};
  }
  return {};
}

}  // namespace raylab
