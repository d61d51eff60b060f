// How many times to render a point: NVBench's rule rather than a fixed count. Run a few
// warm-up frames (caches, clocks, lazy allocation), then measure until there are at least
// `min_runs` samples, at least `min_time_s` of measured time and the relative noise
// (stddev / mean) is at most `target_rel_noise`; give up at `max_runs` or when the next frame
// would not fit in `max_time_s`. A render cannot be interrupted, so the time limit is enforced
// between repetitions.
#pragma once

#include <string>
#include <vector>

namespace raylab {

struct StoppingRule {
  int warmup_runs = 1;
  int min_runs = 5;
  int max_runs = 1000;
  double min_time_s = 0.5;         // measured time summed over the runs
  double target_rel_noise = 0.05;  // stddev / mean of the samples
  double max_time_s = 60;          // per point: warm-up and measured runs together
  // The points that differ only by variant take their measured frames in turns (one each a
  // round, each under its own rule, whose time is then its own frames), so that a drift of
  // the machine falls on all of them (raylab run, experiments/README.md).
  bool interleave = false;
};

struct SampleStats {
  double median = 0, mean = 0, min = 0, max = 0;
  double stddev = 0;     // sample standard deviation (n - 1); 0 for one sample
  double rel_noise = 0;  // stddev / mean; 0 when mean is 0
};

// Throws std::invalid_argument for an empty list.
SampleStats compute_stats(const std::vector<double>& samples);

struct StopDecision {
  bool stop = false;
  bool timed_out = false;  // stopped by the time limit before min_runs: the point failed
  std::string reason;      // "target noise reached", "max runs reached", ...
};

// `samples_ms`: the measured runs so far (the time noise is judged on: kernel time for GPU
// variants when present, else wall time). `elapsed_s`: time spent on the point since its first
// warm-up run. `next_run_s`: what the next run is expected to take (the mean so far).
StopDecision should_stop(const StoppingRule& rule, const std::vector<double>& samples_ms,
                         double elapsed_s, double next_run_s);

}  // namespace raylab
