// A rough cost model for --dry-run and the ETA before any point has run: rays per frame times
// objects tested per ray (all of them for the paper's brute-force variants, about 4 log2 n for
// those over a BVH) over a per-device rate.
// During a run the ETA scales these estimates by how far off they were for the points done.
#pragma once

#include <vector>

#include "experiments/spec.h"
#include "experiments/sweep.h"

namespace raylab {

// One frame of `variant` at `settings` on the point's scene.
double estimate_frame_seconds(const ExperimentSpec& spec, const Point& point,
                              const std::string& variant, const RenderSettings& settings);

// Per point: its repetitions under the stopping rule, its metrics pass, and the references it
// is the first to need.
std::vector<double> estimate_plan_seconds(const ExperimentSpec& spec,
                                          const std::vector<Point>& points);

}  // namespace raylab
