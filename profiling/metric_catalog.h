// The paper's nvprof metrics, mapped to the Perfworks metrics CUPTI measures on compute
// capability 7.0 and newer (docs/cupti-metrics.md, section 2), with the formula that turns raw
// hardware values into the nvprof-style number. Host-only: nothing here needs a GPU.
#pragma once

#include <map>
#include <string>
#include <vector>

namespace raylab {

struct CatalogMetric {
  std::string name;         // nvprof name (gld_efficiency) or a raw hardware metric name
  std::string description;  // one line, as in the paper's Table 1
  std::string unit;         // "%", "bytes/s", "count", ...
  std::vector<std::string> hw_metrics;  // Perfworks metrics it is computed from
  std::string formula;                  // human-readable, e.g. "dadd + dmul + 2 * dfma"
  bool is_percentage = false;
  double min_value = 0, max_value = 0;  // possible range; max may be +inf
};

// Every catalog metric, in the order of the paper's Table 1 first.
const std::vector<CatalogMetric>& metric_catalog();

// nullptr when `name` is not a catalog metric.
const CatalogMetric* find_metric(const std::string& name);

// "paper" -> the paper's Table 1 metrics + flop_count_dp + branch_efficiency + divergent_branch;
// "roofline" -> what a roofline line needs (profiling/roofline.h); "all" -> the catalog; else comma-separated names (catalog names or raw hardware metric names
// like smsp__inst_executed.sum). Throws std::invalid_argument naming an unknown metric.
std::vector<std::string> expand_metric_list(const std::string& spec);

// The catalog entry for a catalog name, or a pass-through entry for a raw hardware metric name
// (hw_metrics = {name}, formula = name). Throws std::invalid_argument for anything else.
CatalogMetric resolve_metric(const std::string& name);

// True for names shaped like Perfworks metrics (unit__counter.rollup[.submetric]).
bool is_raw_hw_metric_name(const std::string& name);

// The union of the hardware metrics needed for `metrics` (catalog or raw names), sorted and
// without duplicates: what the range profiler is configured with.
std::vector<std::string> hw_metrics_for(const std::vector<std::string>& metrics);

// Evaluate catalog metrics from raw hardware values (host-only, testable without a GPU).
// Throws std::invalid_argument when a needed hardware value is missing.
double evaluate_metric(const CatalogMetric& m, const std::map<std::string, double>& hw_values);

// How a metric aggregates over the kernels of one frame: counts are summed, rates and
// percentages are duration-weighted means.
bool metric_is_additive(const CatalogMetric& m);

}  // namespace raylab
