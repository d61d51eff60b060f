// One point of a sweep, start to end: the scene (built once for a run of points that share
// it), the renderer, warm-up and measured runs under the stopping rule, the metrics pass, the
// error against the references and the kept image, returned as one record. The same code runs
// a point in `raylab run` itself and in a worker process of a multi-GPU run (worker.h).
#pragma once

#include <csignal>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "experiments/spec.h"
#include "experiments/sweep.h"

namespace raylab {

// Thrown by PointRunner::run when a signal asked the run to stop: the point is dropped.
struct PointInterrupted {};

// For tests only, never for measurements: a point whose id matches this --only pattern stalls
// before it renders (saying so in a note naming the point) until the run is asked to stop, so
// that a test can kill a job while it is on a known point (tests/python/test_slurm.py).
inline constexpr const char* kPointStallTestHook = "RAYLAB_TEST_POINT_STALL_ON";

// A record with every field of the schema, status ok and nothing measured yet; also what a
// point that never got to run (its worker died) is recorded from.
nlohmann::json empty_record(const ExperimentSpec& spec, const Point& point);

// "scene=NAME[;spheres=N]": the points that share a scene (and its references).
std::string scene_key(const ExperimentSpec& spec, const Point& point);

class PointRunner {
 public:
  // `results_path` places the reference cache and the kept images beside the results;
  // `gpu_name` is what CUDA points record in `gpu` ("" = unknown); `note` gets one-line
  // messages such as "rendered a reference in 812 ms" (may be empty).
  PointRunner(const ExperimentSpec& spec, const std::string& results_path, std::string gpu_name,
              const volatile std::sig_atomic_t* stop_requested,
              std::function<void(const std::string&)> note);
  ~PointRunner();
  PointRunner(const PointRunner&) = delete;
  PointRunner& operator=(const PointRunner&) = delete;

  // The point's record; a failure is a record with status "failed", not an exception. Throws
  // PointInterrupted only.
  nlohmann::json run(const Point& point);

  // Points that share their scene and settings (differing by variant): their measured frames
  // in turns, one each per round, each point under its own stopping rule, the rule's time
  // being the point's own frames (spec repetitions.interleave). Records in the points' order.
  std::vector<nlohmann::json> run_interleaved(const std::vector<const Point*>& points);

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace raylab
