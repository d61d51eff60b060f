// The calibration checks (host code), and CalibrationWork without CUDA, which cannot run.
#include <cmath>
#include <stdexcept>

#include "profiling/calibration.h"

namespace raylab {

const std::vector<std::string>& calibration_counters() {
  static const std::vector<std::string> names = {
      "dram__bytes_read.sum", "lts__t_sectors_srcunit_tex_op_read.sum",
      "lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum"};
  return names;
}

std::vector<CalibrationCheck> check_calibration(const std::vector<CalibrationExpectation>& expected,
                                                const MetricsResult& result) {
  constexpr double kCountTolerance = 0.01, kDramTolerance = 0.03;
  std::vector<CalibrationCheck> checks;
  for (const CalibrationExpectation& e : expected) {
    const KernelMetrics* kernel = nullptr;
    for (const KernelMetrics& k : result.kernels)
      if (k.name.find(e.kernel) != std::string::npos) kernel = &k;
    auto value = [&](const std::string& name) {
      if (!kernel) return std::nan("");
      auto it = kernel->values.find(name);
      return it == kernel->values.end() ? std::nan("") : it->second.value;
    };
    auto check = [&](std::string quantity, double measured, double low, double high) {
      checks.push_back({e.kernel, std::move(quantity), measured, low, high,
                        measured >= low && measured <= high});  // NaN fails
    };
    const double sectors = value("lts__t_sectors_srcunit_tex_op_read.sum");
    const double hits = value("lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum");
    const double count = double(e.l2_read_sectors), dram = double(e.dram_bytes);
    check("L2 TEX read sectors", sectors, count * (1 - kCountTolerance),
          count * (1 + kCountTolerance));
    check("L2 TEX read hit %", sectors > 0 ? 100 * hits / sectors : std::nan(""),
          e.min_l2_read_hit_pct, e.max_l2_read_hit_pct);
    check("DRAM bytes read", value("dram__bytes_read.sum"),
          result.cache_control == CacheControl::kAll ? dram * (1 - kDramTolerance) : 0,
          dram * (1 + kDramTolerance));
  }
  return checks;
}

std::string CalibrationWork::summary() const {
  const std::string resident =
      resident_percent_ == 25 ? "a quarter-L2 buffer"
                              : "a buffer of " + std::to_string(resident_percent_) + "% of the L2";
  // Appended from a std::string: "(" + std::string draws GCC 12's false -Wrestrict at -O3.
  return std::string("(")
      .append(std::to_string(kStreamSweeps))
      .append(" sweeps over 8x the L2, ")
      .append(resident)
      .append(" read ")
      .append(std::to_string(kResidentRepeats))
      .append("x)");
}

#ifndef RAYLAB_HAVE_CUDA
std::string CalibrationWork::prepare() {
  return "calibration: raylab was built without CUDA (no nvcc at configure time)";
}

RenderStats CalibrationWork::run() {
  throw std::logic_error("CalibrationWork::run in a build without CUDA");
}
#endif

}  // namespace raylab
