// Points done and the ETA of a run, for the progress events: the cost model's estimates of the
// points left, scaled by how far off the model was for the points done in this session, and
// divided over the workers that run them side by side. Points are grouped in lanes (the GPU
// workers, the host worker); the ETA is that of the lane that finishes last.
#pragma once

#include <chrono>
#include <string>
#include <vector>

#include "experiments/runner.h"

namespace raylab {

class RunProgress {
 public:
  // lane_of[i]: the lane of plan point i (empty: all in lane 0); lane_width[l]: its workers.
  RunProgress(const ExperimentSpec& spec, const Plan& plan, std::vector<int> lane_of = {},
              std::vector<int> lane_width = {1});

  // For point_started: the point i about to run on `worker`.
  Progress starting(size_t i, const std::string& worker) const;
  // Counts point i done after `seconds` of its own; for point_finished.
  Progress finished(size_t i, double seconds, const std::string& worker);
  // Point i will not run in this session (no worker left for it).
  void dropped(size_t i);

  size_t done() const { return done_; }
  size_t total() const { return total_; }

 private:
  Progress make(size_t i, const std::string& worker) const;
  double eta_s() const;

  const ExperimentSpec& spec_;
  const Plan& plan_;
  std::vector<int> lane_of_;
  std::vector<int> lane_width_;
  std::vector<double> lane_left_s_;             // estimates of the points not yet done, per lane
  double estimate_done_ = 0, actual_done_ = 0;  // this session, for scaling the estimates
  size_t done_ = 0, total_ = 0;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace raylab
