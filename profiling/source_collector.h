// Source-level profiling on the GPU: per-instruction counters from the CUPTI SASS metrics API and
// PC samples with their stall reasons from the CUPTI PC sampling API, mapped to source lines
// through the cubins of the loaded modules (docs/cupti-metrics.md, section 3), and checked
// against the range profiler's kernel-level counters of the same frame.
//
// CUPTI allows one subscriber per process, and the cubins come from a module-loaded callback,
// so capture must start before the process's first CUDA call: start_cubin_capture() switches
// module loading to eager (every module loads, and is captured, with the context) and
// subscribes; collect_source_profile() ends that subscription before the range profiler needs
// its own.
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <string>

#include "profiling/source_profile.h"

namespace raylab {

// Before the first CUDA call of the process. Returns "" or why cubins will not be captured
// (built without CUPTI, CUPTI missing, CUPTI refusing the subscription).
std::string start_cubin_capture();
// Ends the capture's subscription; the cubins captured so far are kept. Idempotent.
void stop_cubin_capture();
// How many module cubins were captured (for messages and tests).
size_t captured_cubin_count();

struct SourceCollectOptions {
  bool sass = true;
  bool sampling = true;
  // log2 of the sampling period in cycles (5 to 31); 0 keeps CUPTI's default for the device.
  int sampling_period_log2 = 0;
  // Check the per-line sums against the range profiler's <metric>.sum of the same frame.
  bool kernel_level_check = true;
  // The frame's pixels, for the advisor's per-pixel counts (0: unknown; see advisor.h).
  uint64_t pixels = 0;
  // The features the scene uses, for the advisor's unneeded-features cause (advisor.h).
  std::optional<uint32_t> scene_features;
};

// The parts of a source-profile document (docs/results-schema.md) that come from the GPU:
// `sass`, `sampling`, `costs`, `check` and `kernels`. `work` runs one frame (it is called once
// plain, once per pass, and once per range-profiler pass). Never throws for the expected
// failures (no GPU, no CUPTI, no permission, another profiler holding the device, sampling not
// supported): the part concerned gets status "unavailable" with a one-line reason. Exceptions
// from `work` propagate.
nlohmann::json collect_source_profile(const std::function<void()>& work,
                                      const SourceCollectOptions& options,
                                      const std::string& source_root);

// The checkout raylab was built from (line paths are recorded relative to it).
const char* build_source_root();

}  // namespace raylab
