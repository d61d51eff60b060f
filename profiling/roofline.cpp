#include "profiling/roofline.h"

#include <cmath>
#include <cstdio>

namespace raylab {
namespace {

// 1234 -> "1.23 k", 800 -> "800 ": a prefix for the unit that follows.
std::string si(double v) {
  static const char* prefixes[] = {"", "k", "M", "G", "T", "P"};
  int p = 0;
  while (std::fabs(v) >= 1000 && p < 5) {
    v /= 1000;
    ++p;
  }
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.3g %s", v, prefixes[p]);
  return buf;
}

}  // namespace

const std::vector<std::string>& roofline_metric_names() {
  static const std::vector<std::string> names = {
      "inst_executed",    "l1_bytes",       "l2_bytes",        "dram_bytes",
      "issue_slots_used", "l2_pct_of_peak", "dram_pct_of_peak"};
  return names;
}

std::optional<RooflineLine> roofline_line(const std::string& kernel,
                                          const std::map<std::string, MetricValue>& values,
                                          double kernel_ms, uint64_t rays) {
  for (const std::string& name : roofline_metric_names())
    if (!values.count(name) || !std::isfinite(values.at(name).value)) return std::nullopt;
  if (rays == 0 || !(kernel_ms > 0)) return std::nullopt;
  const auto per_ray = [&](const char* name) { return values.at(name).value / double(rays); };
  RooflineLine line;
  line.kernel = kernel;
  line.kernel_ms = kernel_ms;
  line.rays = rays;
  line.rays_per_second = double(rays) / (kernel_ms * 1e-3);
  line.warp_instructions_per_ray = per_ray("inst_executed");
  line.l1_bytes_per_ray = per_ray("l1_bytes");
  line.l2_bytes_per_ray = per_ray("l2_bytes");
  line.dram_bytes_per_ray = per_ray("dram_bytes");
  line.issue_slots_used_pct = values.at("issue_slots_used").value;
  line.l2_pct_of_peak = values.at("l2_pct_of_peak").value;
  line.dram_pct_of_peak = values.at("dram_pct_of_peak").value;
  line.nearest_limit = "issue rate";
  line.nearest_limit_pct = line.issue_slots_used_pct;
  if (line.l2_pct_of_peak > line.nearest_limit_pct) {
    line.nearest_limit = "L2 bandwidth";
    line.nearest_limit_pct = line.l2_pct_of_peak;
  }
  if (line.dram_pct_of_peak > line.nearest_limit_pct) {
    line.nearest_limit = "DRAM bandwidth";
    line.nearest_limit_pct = line.dram_pct_of_peak;
  }
  return line;
}

std::string format_roofline(const RooflineLine& l) {
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "%srays/s | %.4g warp inst/ray | L1 %sB/ray, L2 %sB/ray, DRAM %sB/ray | issue "
                "slots %.1f%% used, L2 %.1f%%, DRAM %.1f%% of peak: nearest limit %s (%.1f%%)",
                si(l.rays_per_second).c_str(), l.warp_instructions_per_ray,
                si(l.l1_bytes_per_ray).c_str(), si(l.l2_bytes_per_ray).c_str(),
                si(l.dram_bytes_per_ray).c_str(), l.issue_slots_used_pct, l.l2_pct_of_peak,
                l.dram_pct_of_peak, l.nearest_limit.c_str(), l.nearest_limit_pct);
  return buf;
}

nlohmann::json to_json(const RooflineLine& l) {
  return {{"kernel", l.kernel},
          {"kernel_ms", l.kernel_ms},
          {"rays", l.rays},
          {"rays_per_second", l.rays_per_second},
          {"warp_instructions_per_ray", l.warp_instructions_per_ray},
          {"l1_bytes_per_ray", l.l1_bytes_per_ray},
          {"l2_bytes_per_ray", l.l2_bytes_per_ray},
          {"dram_bytes_per_ray", l.dram_bytes_per_ray},
          {"issue_slots_used_pct", l.issue_slots_used_pct},
          {"l2_pct_of_peak", l.l2_pct_of_peak},
          {"dram_pct_of_peak", l.dram_pct_of_peak},
          {"nearest_limit", l.nearest_limit},
          {"nearest_limit_pct", l.nearest_limit_pct}};
}

}  // namespace raylab
