// A roofline-style line per kernel: what the kernel achieved (rays per second, instructions and
// bytes per ray) next to how much of the SM's issue rate and of the memory system's bandwidth it
// used, so the distance to the limit shows beside the time. CUDA-free: the counters come from the
// range profiler (the catalog's "roofline" group), the rays and times from the traced run.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "profiling/metrics_collector.h"

namespace raylab {

struct RooflineLine {
  std::string kernel;          // a kernel's name, or "all kernels" for the frame
  double kernel_ms = 0;        // its time in the timed run (the metrics pass replays, so not that)
  uint64_t rays = 0;           // the frame's rays: every kernel of a frame is charged all of them
  double rays_per_second = 0;  // rays over this kernel's time
  double warp_instructions_per_ray = 0;  // smsp__inst_executed.sum / rays
  double l1_bytes_per_ray = 0, l2_bytes_per_ray = 0, dram_bytes_per_ray = 0;
  double issue_slots_used_pct = 0;  // of the SM sub-partitions' one instruction a cycle
  double l2_pct_of_peak = 0, dram_pct_of_peak = 0;
  // The nearest limit and its share: the issue rate, L2 or DRAM bandwidth, whichever is used most.
  std::string nearest_limit;
  double nearest_limit_pct = 0;
};

// The catalog metrics a roofline line needs ("--metrics roofline").
const std::vector<std::string>& roofline_metric_names();

// The line for one kernel (or a frame) from its metric values; nullopt when a needed metric is
// missing, or there are no rays or no time to divide by.
std::optional<RooflineLine> roofline_line(const std::string& kernel,
                                          const std::map<std::string, MetricValue>& values,
                                          double kernel_ms, uint64_t rays);

// "5.12 Grays/s | 412 warp inst/ray | L1 1.23 kB/ray, L2 220 B/ray, DRAM 3.1 B/ray | issue
// slots 41.2% used, L2 12.0%, DRAM 0.4% of peak: nearest limit issue rate (41.2%)"
std::string format_roofline(const RooflineLine& line);

nlohmann::json to_json(const RooflineLine& line);

}  // namespace raylab
