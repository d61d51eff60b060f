// Calibration kernels for the collector: two kernels whose L2 and DRAM traffic is known from
// their code, so the collector's cache counters can be checked against arithmetic and not only
// against another tool. The paper's kernels cannot serve: cuda-fixed's recursion stack is about
// the L2's size, and its L2 and DRAM counts move with the stack's stride under ncu as much as
// they differ between the tools (reports/baselines/metric-validation-h100.md).
//   calibrate_stream_read   sweeps 32 times over a buffer 8x the L2's size, L2-only loads
//                           (ld.global.cg): L2 TEX read sectors = bytes / 32; each sweep has
//                           evicted the last one's lines, so DRAM reads = bytes read, hits ~0.
//   calibrate_l2_resident   reads a quarter-L2 buffer 1024 times the same way: the same sector
//                           count; only the first read of a sector misses.
// Both run for milliseconds, so the few microseconds by which a profiler's range may exceed a
// kernel stay under the validation's 1% in the per-second metrics.
// Built without CUDA, prepare() fails with the reason.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "profiling/device_memory.h"
#include "profiling/metrics_collector.h"
#include "renderers/renderer.h"

namespace raylab {

// What one calibration kernel must show, from its code and sizes.
struct CalibrationExpectation {
  std::string kernel;
  uint64_t bytes_read = 0;           // bytes the kernel loads, all through L2
  uint64_t l2_read_sectors = 0;      // = bytes_read / 32
  uint64_t dram_bytes = 0;           // DRAM reads from an evicted L2
  double min_l2_read_hit_pct = 0;    // lower bound on the TEX read hit rate
  double max_l2_read_hit_pct = 100;  // upper bound on it (from an evicted L2)
};

class CalibrationWork {
 public:
  static constexpr int kStreamSweeps = 32;       // over the stream buffer, 8x the L2
  static constexpr int kResidentRepeats = 1024;  // reads of the resident buffer
  // Allocates and zeroes the buffers on the current device: "" or the one-line reason.
  std::string prepare();
  // Launches both kernels once and waits: wall time, and their time by CUDA events.
  RenderStats run();
  const std::vector<CalibrationExpectation>& expectations() const { return expected_; }
  // "(32 sweeps over 8x the L2, a quarter-L2 buffer read 1024x)", with the resident buffer's
  // share of the L2 as prepared.
  std::string summary() const;

 private:
  DeviceMemory stream_, resident_;
  DeviceMemory sink_;  // one word
  int blocks_ = 0;
  size_t resident_percent_ = 25;  // of the L2
  std::vector<CalibrationExpectation> expected_;
};

// The raw counters the checks read, collected besides whatever metrics were asked for.
const std::vector<std::string>& calibration_counters();

// One comparison of a measured counter with what the kernel's code implies.
struct CalibrationCheck {
  std::string kernel, quantity;  // e.g. "calibrate_stream_read", "L2 TEX read sectors"
  double measured = 0;
  double low = 0, high = 0;  // the accepted range
  bool ok = false;
};

// Checks a collection of the calibration work (with calibration_counters() among its
// metrics): L2 read sectors within 1% of the count; the TEX read hit rate within its bounds;
// DRAM reads at most dram_bytes (+3%), and from an evicted L2 (CacheControl::kAll) at least
// 97% of it. A kernel missing from `result` fails its checks.
std::vector<CalibrationCheck> check_calibration(const std::vector<CalibrationExpectation>& expected,
                                                const MetricsResult& result);

}  // namespace raylab
