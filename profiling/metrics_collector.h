// Hardware metrics of CUDA kernels from the CUPTI range profiler (auto range: one range per
// launch; kernel replay by default, so every metric of the list comes from the same launch), and
// host counters for CPU variants. Metrics come from a pass separate from the timed runs: replay
// serializes and re-runs kernels, so their durations mean nothing.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace raylab {

struct MetricValue {
  double value = 0;
  std::string unit;
  std::vector<std::string> source;  // the hardware metrics it was computed from
};

struct KernelMetrics {
  std::string name;
  int launch = 0;  // launch order within the profiled work
  std::map<std::string, MetricValue> values;
  // gpu__time_duration.sum of this launch in the metrics pass: the weight for aggregation
  // (replay serializes kernels, so never a timing).
  double duration_ns = 0;
};

// What the caches hold when a profiling pass starts; the names are ncu's --cache-control values.
enum class CacheControl {
  // Kernel replay: CUPTI runs each launch once per pass and restores device memory between
  // passes, so a pass finds the caches as the previous pass or the restore left them. Every
  // metric of a launch comes from that launch. DRAM reads and L2 hit rates vary by a few percent
  // from run to run, in ncu (--cache-control none) as here.
  kNone,
  // User replay: the whole work runs once per pass, with L2 evicted before each, as ncu's
  // default (--cache-control all) does. Cache-dependent metrics become reproducible, measured
  // from cold caches; `work` must draw the same launches each time (a render does).
  kAll,
};
const char* to_string(CacheControl c);
// The CUPTI replay mode a cache control runs in: "kernel" or "user".
const char* replay_name(CacheControl c);
// "none" or "all"; anything else throws std::invalid_argument naming the accepted values.
CacheControl parse_cache_control(const std::string& text);

struct CollectOptions {
  CacheControl cache_control = CacheControl::kNone;
};

struct MetricsResult {
  std::string status = "not requested";  // "ok" | "unavailable" | "not requested"
  std::string reason;
  CacheControl cache_control = CacheControl::kNone;
  int passes = 0;
  double collection_ms = 0;
  std::vector<KernelMetrics> kernels;
  // Aggregated over kernels: sums for counts, duration-weighted means for rates/percentages.
  std::map<std::string, MetricValue> values;
};

// Runs `work` (which launches CUDA kernels, e.g. one renderer->render(image)) under the CUPTI
// range profiler with auto range, once (kernel replay) or once per pass (cache control "all").
// Never throws for the expected failures (no GPU, no permission, CUPTI missing, unsupported
// metric): returns status "unavailable" with a one-line reason. Exceptions thrown by `work`
// itself propagate.
MetricsResult collect_gpu_metrics(const std::vector<std::string>& metrics,
                                  const std::function<void()>& work,
                                  const CollectOptions& options = {});

nlohmann::json to_json(const MetricsResult& r);

// Host-only check (no GPU, no driver): are `metrics` (catalog or raw names, or "paper"/"all")
// all valid for `chip` (e.g. "GH100"), and in how many passes would they be collected?
struct ChipMetricCheck {
  bool ok = false;
  std::string reason;  // the first unsupported metric, or why the check could not run
  int passes = 0;
  size_t config_image_bytes = 0;
  std::map<std::string, std::string> units;  // hardware metric -> unit, as CUPTI reports it
};
ChipMetricCheck check_metrics_for_chip(const std::string& chip,
                                       const std::vector<std::string>& metrics);

// Aggregates kernels' values as MetricsResult::values does (sums for counts, duration-weighted
// means for rates and percentages); used for the whole frame and per kernel name.
std::map<std::string, MetricValue> aggregate_metric_values(
    const std::vector<KernelMetrics>& kernels);

struct CpuCounters {
  double wall_ms = 0, cpu_time_ms = 0;
  long peak_rss_bytes = 0;
  bool hw_available = false;
  std::string hw_reason;  // why the hardware counters are unavailable
  uint64_t instructions = 0, cycles = 0, branch_misses = 0;
};

// Runs `work` once on this thread, with perf_event_open counters (inherited by threads it
// starts, e.g. OpenMP workers) where the kernel allows them.
CpuCounters measure_cpu(const std::function<void()>& work);

nlohmann::json to_json(const CpuCounters& c);

}  // namespace raylab
