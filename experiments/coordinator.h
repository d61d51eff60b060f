// A run spread over worker processes: `raylab run SPEC -o RESULTS --devices all|0,1,...`.
//
// - One worker per CUDA device, started with CUDA_VISIBLE_DEVICES naming that device alone
//   (worker_devices.h), so each sees its GPU as device 0. Points of CUDA variants go to them
//   from one shared queue, in plan order, one point at a time: a worker that finishes takes
//   the next point, so a slow point holds up only its own GPU. With repetitions.interleave a
//   group of points that take turns (runner.h, run_groups) goes to one worker as one entry:
//   its GPU points to a device worker, its CPU points to the host worker.
// - Points of CPU variants (and of variants this build lacks, which fail at once) go to one
//   host worker and so run one at a time: two CPU points timed at once would share the cores
//   and slow each other down. They do run while the GPU workers run; those mostly wait on
//   their GPUs, but each still takes some CPU (launches, synchronisation, and any reference it
//   renders on the CPU), so a CPU point timed beside GPU workers is perturbed a little. For CPU
//   timings to publish, run the CPU variants in a run of their own. The host worker sees the
//   first listed GPU, in case its references are rendered by a CUDA variant.
// - Only this process writes the results (ResultsWriter: one append + fsync per record), so
//   crash safety and --resume are those of a one-process run. Each record gains `worker`:
//   which kind of worker ran it, the device index as this process sees it, the GPU's name and
//   UUID as the worker saw it, and the worker's pid (docs/results-schema.md).
// - A worker that dies (killed, crashed) loses only the point it was running, recorded as
//   failed ("worker for GPU 1 (pid 4242) was killed by signal 9 (Killed) while running this
//   point"), which `--resume --retry-failed` runs again. A new worker takes its place; a worker
//   that dies before it is ready, or three times in a row without finishing a point, is not
//   replaced, and when no worker is left for a kind of point, those points are not run (the
//   run is closed incomplete, RunSummary::not_run says why).
// - SIGINT/SIGTERM: no new points are handed out; the busy workers get SIGTERM and stop after
//   their current render, dropping that point, as a one-process run does.
//
// CPU stand-in (for tests on machines without a GPU): with RunOptions::cpu_stands_in_for_gpu
// (RAYLAB_TEST_CPU_STANDS_IN_FOR_GPU=1 for `raylab run`), the device workers take every point,
// CPU variants included, there is no host worker, and the device indices need no GPU behind
// them. Several CPU points then run at once, so their times mean little; records say
// `"stand_in": true` in `worker` and the header says so in `environment.workers`.
#pragma once

#include <nlohmann/json.hpp>

#include "experiments/results_writer.h"
#include "experiments/runner.h"

namespace raylab {

inline constexpr const char* kCpuStandInEnv = "RAYLAB_TEST_CPU_STANDS_IN_FOR_GPU";

// Runs the plan's points that are not done on workers, appending each record to `writer`.
RunSummary run_points_with_workers(const ExperimentSpec& spec, const Plan& plan,
                                   const RunOptions& options, const ProgressEvents& events,
                                   ResultsWriter& writer);

// environment.workers of the header: the devices and their CUDA_VISIBLE_DEVICES, whether
// there is a host worker, and whether the CPU stood in for the GPUs.
nlohmann::json workers_json(const RunOptions& options);

}  // namespace raylab
