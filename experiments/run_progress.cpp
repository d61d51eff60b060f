#include "experiments/run_progress.h"

#include <algorithm>

namespace raylab {

RunProgress::RunProgress(const ExperimentSpec& spec, const Plan& plan, std::vector<int> lane_of,
                         std::vector<int> lane_width)
    : spec_(spec),
      plan_(plan),
      lane_of_(std::move(lane_of)),
      lane_width_(std::move(lane_width)),
      start_(std::chrono::steady_clock::now()) {
  if (lane_of_.empty()) lane_of_.assign(plan.points.size(), 0);
  if (lane_width_.empty()) lane_width_ = {1};
  lane_left_s_.assign(lane_width_.size(), 0.0);
  total_ = plan.points.size();
  for (size_t i = 0; i < plan.points.size(); ++i) {
    if (plan.done[i])
      ++done_;
    else
      lane_left_s_.at(size_t(lane_of_[i])) += plan.estimate_s[i];
  }
}

double RunProgress::eta_s() const {
  double scale = estimate_done_ > 0 ? std::clamp(actual_done_ / estimate_done_, 1e-3, 1e3) : 1.0;
  double eta = 0;
  for (size_t l = 0; l < lane_left_s_.size(); ++l)
    eta = std::max(eta, lane_left_s_[l] * scale / std::max(1, lane_width_[l]));
  return std::max(0.0, eta);
}

Progress RunProgress::make(size_t i, const std::string& worker) const {
  Progress p;
  p.done = done_;
  p.total = total_;
  p.point = &plan_.points.at(i);
  p.label = p.point->label(spec_);
  p.worker = worker;
  p.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  p.eta_s = eta_s();
  return p;
}

Progress RunProgress::starting(size_t i, const std::string& worker) const {
  return make(i, worker);
}

Progress RunProgress::finished(size_t i, double seconds, const std::string& worker) {
  estimate_done_ += plan_.estimate_s[i];
  actual_done_ += seconds;
  lane_left_s_.at(size_t(lane_of_[i])) -= plan_.estimate_s[i];
  ++done_;
  return make(i, worker);
}

void RunProgress::dropped(size_t i) {
  lane_left_s_.at(size_t(lane_of_[i])) -= plan_.estimate_s[i];
}

}  // namespace raylab
