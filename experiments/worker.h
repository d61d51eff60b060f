// The worker side of a multi-GPU run (`raylab run SPEC -o RESULTS --worker`, started by the
// coordinator, coordinator.h): it reads point ids on `in_fd`, one per line, runs each point
// (point_runner.h) and writes one JSON object per line on `out_fd`:
//   {"ready": {"pid", "gpu_name", "gpu_uuid", "cuda_visible_devices"}}  once, at start
//   {"note": "rendered a reference in 812 ms"}                        any time
//   {"record": {...}}                                                 one per point id read
//   {"interrupted": "ID"}                                             stopped (SIGTERM) mid-point
//   {"fatal": "why"}                                                  cannot serve; exits 1
// End of input means no more points: the worker exits 0. It never touches the results file:
// only the coordinator writes it. The reference cache and the images folder beside the results
// are shared with the other workers (references.h locks the cache).
#pragma once

#include <csignal>
#include <string>

namespace raylab {

struct WorkerArgs {
  std::string spec_path;
  std::string spec_sha256;  // the coordinator's; a worker that reads another spec refuses
  std::string results_path;
  int in_fd = 0;
  int out_fd = 1;
  const volatile std::sig_atomic_t* stop_requested = nullptr;
};

// Test hook: a worker given a point whose id matches this pattern (as --only matches) kills
// itself with SIGKILL before running it, as an out-of-memory kill or a driver crash would.
inline constexpr const char* kWorkerKillTestHook = "RAYLAB_TEST_WORKER_KILL_ON";

// Returns the process exit code: 0 at end of input, 1 fatal, 130 interrupted.
int serve_points(const WorkerArgs& args);

}  // namespace raylab
