// Runs an experiment's points: each point is built, timed under the stopping rule, measured
// for metrics and error, and recorded at once. A point that fails (unknown variant, a scene
// the variant refuses, a CUDA error, out of memory, the time limit) becomes a failed record
// and the sweep goes on.
#pragma once

#include <csignal>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "experiments/results_writer.h"
#include "experiments/shard.h"
#include "experiments/spec.h"
#include "experiments/sweep.h"

namespace raylab {

struct RunOptions {
  std::string results_path;
  bool resume = false;        // keep the records already there, run only the other points
  bool retry_failed = false;  // with resume: run failed points again
  std::vector<std::string> only_patterns;  // --only: globs over point ids (any may match)
  std::optional<Shard> shard;              // --shard K/N, applied after --only
  // Set by a signal handler: the runner stops between repetitions, drops the unfinished
  // point and closes the document as incomplete.
  const volatile std::sig_atomic_t* stop_requested = nullptr;

  // --devices: run the points in worker processes, one per CUDA device (coordinator.h). Empty:
  // every point runs in this process, one after the other.
  std::vector<int> devices;
  // The CPU stand-in for tests on machines without a GPU: the device workers take every point,
  // CPU variants included, and no device needs to exist (coordinator.h).
  bool cpu_stands_in_for_gpu = false;
  // How to start a worker: argv of `raylab run SPEC -o RESULTS --worker ...` (cli/run.cpp),
  // run by `worker_program`: this very executable, even if it was rebuilt since it started,
  // so that the workers are always the coordinator's build.
  std::vector<std::string> worker_command;
  std::string worker_program = "/proc/self/exe";
};

struct Plan {
  std::vector<Point> points;            // after the spec's filters and --only
  std::vector<bool> done;               // recorded by the run being resumed
  std::vector<double> estimate_s;       // cost model (estimate.h)
  std::vector<nlohmann::json> carried;  // previous records kept (done points and others)
  nlohmann::json previous_header;       // null unless resuming
  std::vector<std::string> warnings;    // unknown variants, a changed spec, ...
  std::optional<Shard> shard;           // the part of the sweep this plan is
  size_t points_before_shard = 0;       // the plan's size before --shard took its part
  size_t remaining() const;
  double remaining_estimate_s() const;
};

// Expands the sweep, applies --only and --shard, and when resuming reads what is already
// recorded. Throws SpecError / std::runtime_error naming the file, std::invalid_argument when
// the results being resumed were started as another shard.
Plan make_plan(const ExperimentSpec& spec, const RunOptions& options);

// The plan's points still to run, as the groups that run together: with
// repetitions.interleave the points that share everything but the variant (in the order of
// their first point, so a scene's points stay together), else each point alone.
std::vector<std::vector<size_t>> run_groups(const ExperimentSpec& spec, const Plan& plan);

struct Progress {
  size_t done = 0;  // points finished in this plan (including those resumed)
  size_t total = 0;
  const Point* point = nullptr;
  std::string label;   // the point being run
  std::string worker;  // which worker runs it ("GPU 1", "host"); empty in a one-process run
  double elapsed_s = 0;
  double eta_s = 0;  // the remaining points, from the cost model scaled by measurements
};

struct ProgressEvents {
  std::function<void(const Progress&)> point_started;
  std::function<void(const Progress&, const nlohmann::json& record)> point_finished;
  std::function<void(const std::string&)> note;  // e.g. "rendering the converged reference"
};

struct RunSummary {
  size_t ran = 0, failed = 0, skipped = 0;
  bool interrupted = false;
  // Points left unrun because no worker could run them (every worker for their kind failed to
  // start or kept dying), and why; the document is closed as incomplete.
  size_t not_run = 0;
  std::string not_run_reason;
  double elapsed_s = 0;
};

// The header line / document head: schema, experiment and environment (clocks at start).
nlohmann::json make_results_header(const ExperimentSpec& spec);

RunSummary run_experiment(const ExperimentSpec& spec, const Plan& plan, const RunOptions& options,
                          const ProgressEvents& events = {});

// Folders beside RESULTS.json: "out/x.json" -> "out/x.refs", "out/x.images".
std::string references_folder_for(const std::string& results_path);
std::string images_folder_for(const std::string& results_path);
// RESULTS.source/: the source-level profiles of a spec with "metrics": "source".
std::string source_folder_for(const std::string& results_path);

}  // namespace raylab
