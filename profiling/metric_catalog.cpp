// The metric catalog and its formula evaluator. Mappings follow the Nsight Compute "nvprof
// Transition Guide" table (docs/cupti-metrics.md, section 2); every hardware metric name here was
// checked against chip GH100 with the CUPTI host API (tests/unit/profiling_catalog_test.cpp
// repeats that check whenever CUPTI is built in).
#include "profiling/metric_catalog.h"

#include "profiling/roofline.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <sstream>
#include <stdexcept>

namespace raylab {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr const char* kOpPrefix = "smsp__sass_thread_inst_executed_op_";

CatalogMetric direct(std::string name, std::string description, std::string unit,
                     std::string hw_metric, bool is_percentage, double min_value,
                     double max_value) {
  return CatalogMetric{std::move(name), std::move(description), std::move(unit), {hw_metric},
                       hw_metric,       is_percentage,          min_value,       max_value};
}

// A hardware metric times a constant (a count of wavefronts as bytes).
CatalogMetric scaled(std::string name, std::string description, std::string unit,
                     const std::string& hw_metric, double factor) {
  char f[32];
  std::snprintf(f, sizeof f, "%g", factor);
  return CatalogMetric{std::move(name),
                       std::move(description),
                       std::move(unit),
                       {hw_metric},
                       hw_metric + " * " + f,
                       false,
                       0,
                       kInf};
}

// Percent of `lookups` that hit: both counted in the same pass (one unit's sectors).
CatalogMetric hit_rate(std::string name, std::string description, const std::string& hits,
                       const std::string& lookups) {
  return CatalogMetric{std::move(name),
                       std::move(description),
                       "%",
                       {hits, lookups},
                       "100 * " + hits + " / " + lookups,
                       true,
                       0,
                       100};
}

CatalogMetric flop_count(std::string name, std::string description, const std::string& p) {
  // An FMA counts as two floating-point operations, as nvprof counted it.
  std::string add = kOpPrefix + p + "add_pred_on.sum";
  std::string mul = kOpPrefix + p + "mul_pred_on.sum";
  std::string fma = kOpPrefix + p + "fma_pred_on.sum";
  return CatalogMetric{std::move(name),
                       std::move(description),
                       "flop",
                       {add, mul, fma},
                       add + " + " + mul + " + 2 * " + fma,
                       false,
                       0,
                       kInf};
}

std::vector<CatalogMetric> build_catalog() {
  std::vector<CatalogMetric> c;
  // The paper's Table 1, in its order.
  c.push_back(direct("shared_efficiency", "Shared memory usage efficiency", "%",
                     "smsp__sass_average_data_bytes_per_wavefront_mem_shared.pct", true, 0, 100));
  // nvprof reported bytes/s, as the paper's table does: here the shared-memory pipe's load
  // wavefronts (the transition guide's mapping, kept as shared_load_wavefront_throughput) times
  // the 128 B one wavefront moves. Not smsp__sass_data_bytes_mem_shared_op_ld: on the H200 that
  // SASS counter gave cuda-fixed, which has no shared memory, zero shared load instructions and
  // zero shared wavefronts, the same 367 MB as cuda-shared, the bytes of their generic (LD)
  // loads (scripts/probes/probe-shared-metric.sh, reports/baselines/shared-metric-probe-h200.md).
  c.push_back(scaled("shared_load_throughput",
                     "Shared memory load throughput (load wavefronts x 128 B)", "bytes/s",
                     "l1tex__data_pipe_lsu_wavefronts_mem_shared_op_ld.sum.per_second", 128));
  // Requested over transferred bytes: above 100% when the threads of a warp load the same
  // address (a broadcast), as every brute-force variant does for each sphere. Measured on H100:
  // 160% for cuda-shared on the paper's scene.
  c.push_back(direct("gld_efficiency", "Global memory load efficiency", "%",
                     "smsp__sass_average_data_bytes_per_sector_mem_global_op_ld.pct", true, 0,
                     kInf));
  c.push_back(direct("gld_throughput", "Global memory load throughput", "bytes/s",
                     "l1tex__t_bytes_pipe_lsu_mem_global_op_ld.sum.per_second", false, 0, kInf));
  // The rest of the paper's metrics (flop_count_dp found the leftover doubles; divergence).
  c.push_back(flop_count("flop_count_dp",
                         "Double-precision floating-point operations (add, mul, 2 x fma)", "d"));
  c.push_back(direct("branch_efficiency", "Ratio of uniform branches to all branches", "%",
                     "smsp__sass_average_branch_targets_threads_uniform.pct", true, 0, 100));
  c.push_back(direct("divergent_branch", "Branch targets where the threads of a warp diverged",
                     "count", "smsp__sass_branch_targets_threads_divergent.sum", false, 0, kInf));
  // Further nvprof metrics the reports use.
  c.push_back(direct("gst_efficiency", "Global memory store efficiency", "%",
                     "smsp__sass_average_data_bytes_per_sector_mem_global_op_st.pct", true, 0,
                     100));
  c.push_back(direct("gst_throughput", "Global memory store throughput", "bytes/s",
                     "l1tex__t_bytes_pipe_lsu_mem_global_op_st.sum.per_second", false, 0, kInf));
  c.push_back(scaled("shared_store_throughput",
                     "Shared memory store throughput (store wavefronts x 128 B)", "bytes/s",
                     "l1tex__data_pipe_lsu_wavefronts_mem_shared_op_st.sum.per_second", 128));
  c.push_back(
      direct("shared_load_wavefront_throughput",
             "Shared memory load wavefronts per second (transition-guide mapping)", "wavefronts/s",
             "l1tex__data_pipe_lsu_wavefronts_mem_shared_op_ld.sum.per_second", false, 0, kInf));
  c.push_back(
      direct("shared_store_wavefront_throughput",
             "Shared memory store wavefronts per second (transition-guide mapping)", "wavefronts/s",
             "l1tex__data_pipe_lsu_wavefronts_mem_shared_op_st.sum.per_second", false, 0, kInf));
  c.push_back(direct("shared_ld_bank_conflict", "Shared memory load bank conflicts", "count",
                     "l1tex__data_bank_conflicts_pipe_lsu_mem_shared_op_ld.sum", false, 0, kInf));
  c.push_back(direct("shared_st_bank_conflict", "Shared memory store bank conflicts", "count",
                     "l1tex__data_bank_conflicts_pipe_lsu_mem_shared_op_st.sum", false, 0, kInf));
  c.push_back(flop_count("flop_count_sp",
                         "Single-precision floating-point operations (add, mul, 2 x fma)", "f"));
  // nvprof gave achieved_occupancy as a 0-1 fraction; Perfworks and this catalog give percent.
  c.push_back(direct("achieved_occupancy",
                     "Active warps per active cycle over the maximum warps per SM", "%",
                     "sm__warps_active.avg.pct_of_peak_sustained_active", true, 0, 100));
  c.push_back(direct("warp_execution_efficiency",
                     "Average active threads per warp instruction over the warp size", "%",
                     "smsp__thread_inst_executed_per_inst_executed.pct", true, 0, 100));
  // nvprof's ipc is per multiprocessor; an SM of CC 7.0+ issues at most 4 warp instructions a
  // cycle (one per sub-partition).
  c.push_back(direct("ipc", "Warp instructions executed per active cycle, per SM",
                     "instructions/cycle", "sm__inst_executed.avg.per_cycle_active", false, 0, 4));
  c.push_back(direct("inst_executed", "Warp instructions executed", "count",
                     "smsp__inst_executed.sum", false, 0, kInf));
  c.push_back(direct("sm_efficiency", "Cycles with at least one warp active, per SM sub-partition",
                     "%", "smsp__cycles_active.avg.pct_of_peak_sustained_elapsed", true, 0, 100));
  c.push_back(direct("dram_read_throughput", "Device memory read throughput", "bytes/s",
                     "dram__bytes_read.sum.per_second", false, 0, kInf));
  // nvprof's l2_tex_* counted the requests of the texture unit (the SMs' L1TEX) alone, as these
  // do. The all-client rates (lts__t_sector_hit_rate.pct) also count other L2 clients: on the
  // calibration's L2-resident kernel (H200) they read 2.3 points below ncu's under kernel replay
  // only, while its TEX counts matched ncu's to the sector (other traffic in the range; CUPTI's
  // memory restore between passes is the likely client).
  c.push_back(hit_rate("l2_tex_hit_rate", "L2 hit rate for all requests from the texture unit",
                       "lts__t_sectors_srcunit_tex_lookup_hit.sum",
                       "lts__t_sectors_srcunit_tex.sum"));
  c.push_back(hit_rate("l2_tex_read_hit_rate", "L2 hit rate for reads from the texture unit",
                       "lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum",
                       "lts__t_sectors_srcunit_tex_op_read.sum"));
  c.push_back(direct("local_load_transactions", "Local memory load sectors (register spills)",
                     "sectors", "l1tex__t_sectors_pipe_lsu_mem_local_op_ld.sum", false, 0, kInf));
  c.push_back(direct("local_store_transactions", "Local memory store sectors (register spills)",
                     "sectors", "l1tex__t_sectors_pipe_lsu_mem_local_op_st.sum", false, 0, kInf));
  c.push_back(direct("local_load_bytes", "Local memory bytes loaded", "bytes",
                     "l1tex__t_bytes_pipe_lsu_mem_local_op_ld.sum", false, 0, kInf));
  c.push_back(direct("local_store_bytes", "Local memory bytes stored", "bytes",
                     "l1tex__t_bytes_pipe_lsu_mem_local_op_st.sum", false, 0, kInf));
  c.push_back(direct("gpu_time_duration", "Kernel duration during the metrics pass", "ns",
                     "gpu__time_duration.sum", false, 0, kInf));
  // The roofline group (profiling/roofline.h): bytes at each level of the memory system, and how
  // much of the issue rate and of the L2 and DRAM bandwidth a kernel used. An SM sub-partition
  // issues at most one warp instruction a cycle; over elapsed cycles, so idle ones count.
  c.push_back(direct("l1_bytes", "Bytes of global, local and texture requests at the L1TEX tags",
                     "bytes", "l1tex__t_bytes.sum", false, 0, kInf));
  c.push_back(direct("l2_bytes", "Bytes at the L2 slices' tags, every client", "bytes",
                     "lts__t_bytes.sum", false, 0, kInf));
  c.push_back(direct("dram_bytes", "Device memory bytes read and written", "bytes",
                     "dram__bytes.sum", false, 0, kInf));
  c.push_back(direct("issue_slots_used",
                     "Cycles in which an SM sub-partition issued an instruction, of all elapsed",
                     "%", "smsp__issue_active.avg.pct_of_peak_sustained_elapsed", true, 0, 100));
  c.push_back(direct("l2_pct_of_peak", "L2 sector throughput, of the slices' peak", "%",
                     "lts__t_sectors.avg.pct_of_peak_sustained_elapsed", true, 0, 100));
  c.push_back(direct("dram_pct_of_peak", "Device memory throughput, of its peak", "%",
                     "dram__bytes.sum.pct_of_peak_sustained_elapsed", true, 0, 100));
  return c;
}

const std::vector<std::string>& paper_metric_names() {
  static const std::vector<std::string> names = {
      "shared_efficiency", "shared_load_throughput", "gld_efficiency",  "gld_throughput",
      "flop_count_dp",     "branch_efficiency",      "divergent_branch"};
  return names;
}

std::string trim(const std::string& s) {
  size_t b = s.find_first_not_of(" \t\n\r");
  if (b == std::string::npos) return "";
  size_t e = s.find_last_not_of(" \t\n\r");
  return s.substr(b, e - b + 1);
}

// A small recursive-descent evaluator for formulas: + - * /, parentheses, numbers and
// hardware metric names. The human-readable formula is the single source of truth, so what
// --list-metrics prints is exactly what is computed.
class FormulaEvaluator {
 public:
  FormulaEvaluator(const std::string& text, const std::map<std::string, double>& values,
                   const std::string& metric)
      : text_(text), values_(values), metric_(metric) {}

  double evaluate() {
    double v = expression();
    skip_space();
    if (pos_ != text_.size()) fail("unexpected '" + text_.substr(pos_, 1) + "'");
    return v;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw std::invalid_argument("metric " + metric_ + ": formula \"" + text_ + "\": " + what);
  }
  void skip_space() {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
  }
  bool accept(char c) {
    skip_space();
    if (pos_ < text_.size() && text_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  double expression() {
    double v = term();
    for (;;) {
      if (accept('+'))
        v += term();
      else if (accept('-'))
        v -= term();
      else
        return v;
    }
  }
  double term() {
    double v = factor();
    for (;;) {
      if (accept('*')) {
        v *= factor();
      } else if (accept('/')) {
        double d = factor();
        // A ratio of nothing over nothing is 0, as Perfworks reports ratios of empty counters.
        v = d == 0 ? 0 : v / d;
      } else {
        return v;
      }
    }
  }
  double factor() {
    skip_space();
    if (accept('(')) {
      double v = expression();
      if (!accept(')')) fail("missing ')'");
      return v;
    }
    if (accept('-')) return -factor();
    if (pos_ >= text_.size()) fail("unexpected end");
    char c = text_[pos_];
    if (std::isdigit(static_cast<unsigned char>(c)) || c == '.') {
      size_t used = 0;
      double v = std::stod(text_.substr(pos_), &used);
      pos_ += used;
      return v;
    }
    if (std::isalpha(static_cast<unsigned char>(c)) || c == '_') {
      size_t start = pos_;
      while (pos_ < text_.size() && (std::isalnum(static_cast<unsigned char>(text_[pos_])) ||
                                     text_[pos_] == '_' || text_[pos_] == '.'))
        ++pos_;
      std::string name = text_.substr(start, pos_ - start);
      auto it = values_.find(name);
      if (it == values_.end()) fail("no value for hardware metric " + name);
      return it->second;
    }
    fail("unexpected '" + std::string(1, c) + "'");
  }

  const std::string& text_;
  const std::map<std::string, double>& values_;
  const std::string& metric_;
  size_t pos_ = 0;
};

}  // namespace

const std::vector<CatalogMetric>& metric_catalog() {
  static const std::vector<CatalogMetric> catalog = build_catalog();
  return catalog;
}

const CatalogMetric* find_metric(const std::string& name) {
  for (const CatalogMetric& m : metric_catalog())
    if (m.name == name) return &m;
  return nullptr;
}

bool is_raw_hw_metric_name(const std::string& name) {
  // unit__counter[.rollup[.submetric]]: lower-case letters, digits, '_' and '.', with the "__"
  // that separates the hardware unit from the counter.
  size_t sep = name.find("__");
  if (sep == std::string::npos || sep == 0 || sep + 2 >= name.size()) return false;
  for (char c : name)
    if (!(std::islower(static_cast<unsigned char>(c)) ||
          std::isdigit(static_cast<unsigned char>(c)) || c == '_' || c == '.'))
      return false;
  return name.back() != '.';
}

CatalogMetric resolve_metric(const std::string& name) {
  if (const CatalogMetric* m = find_metric(name)) return *m;
  if (!is_raw_hw_metric_name(name)) {
    std::string known;
    for (const CatalogMetric& m : metric_catalog()) known += (known.empty() ? "" : ", ") + m.name;
    throw std::invalid_argument("unknown metric '" + name +
                                "': not in the catalog (raylab profile --list-metrics) and not a "
                                "hardware metric name like smsp__inst_executed.sum; catalog: " +
                                known);
  }
  CatalogMetric raw;
  raw.name = name;
  raw.description = "hardware metric";
  raw.hw_metrics = {name};
  raw.formula = name;
  raw.is_percentage = name.ends_with(".pct");
  raw.unit = raw.is_percentage ? "%" : name.ends_with(".per_second") ? "/s" : "";
  raw.min_value = -kInf;
  raw.max_value = kInf;
  if (raw.is_percentage) raw.min_value = 0;
  return raw;
}

std::vector<std::string> expand_metric_list(const std::string& spec) {
  std::string s = trim(spec);
  if (s == "paper") return paper_metric_names();
  if (s == "roofline") return roofline_metric_names();
  if (s == "all") {
    std::vector<std::string> names;
    for (const CatalogMetric& m : metric_catalog()) names.push_back(m.name);
    return names;
  }
  std::vector<std::string> names;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    item = trim(item);
    if (item.empty()) continue;
    if (item == "paper" || item == "roofline" || item == "all") {
      for (const std::string& n : expand_metric_list(item))
        if (std::find(names.begin(), names.end(), n) == names.end()) names.push_back(n);
      continue;
    }
    resolve_metric(item);  // throws naming the unknown metric
    if (std::find(names.begin(), names.end(), item) == names.end()) names.push_back(item);
  }
  if (names.empty())
    throw std::invalid_argument("empty metric list '" + spec +
                                "': use paper, all, or comma-separated metric names");
  return names;
}

std::vector<std::string> hw_metrics_for(const std::vector<std::string>& metrics) {
  std::set<std::string> hw;
  for (const std::string& name : metrics)
    for (const std::string& h : resolve_metric(name).hw_metrics) hw.insert(h);
  return {hw.begin(), hw.end()};
}

double evaluate_metric(const CatalogMetric& m, const std::map<std::string, double>& hw_values) {
  return FormulaEvaluator(m.formula, hw_values, m.name).evaluate();
}

bool metric_is_additive(const CatalogMetric& m) {
  if (m.is_percentage) return false;
  if (find_metric(m.name)) return m.unit.find('/') == std::string::npos;
  // Raw names: only plain sums add up across kernels.
  return m.name.ends_with(".sum");
}

}  // namespace raylab
