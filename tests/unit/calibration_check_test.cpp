// check_calibration on made-up collections: host-only, no GPU.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "profiling/calibration.h"

namespace raylab {
namespace {

const std::vector<CalibrationExpectation> kExpected = {
    {"calibrate_stream_read", 1 << 30, (1 << 30) / 32, 1 << 30, 0, 12.5},
    {"calibrate_l2_resident", 16 << 20, (16 << 20) / 32, 1 << 20, 87.5, 100},
};

KernelMetrics kernel(const std::string& name, double sectors, double hits, double dram) {
  KernelMetrics k;
  k.name = name;
  k.values["lts__t_sectors_srcunit_tex_op_read.sum"].value = sectors;
  k.values["lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum"].value = hits;
  k.values["dram__bytes_read.sum"].value = dram;
  return k;
}

MetricsResult exact(CacheControl cache) {
  MetricsResult r;
  r.status = "ok";
  r.cache_control = cache;
  // As the launch log names them: demangled, possibly with template arguments.
  r.kernels = {kernel("calibrate_stream_read", (1 << 30) / 32, 0, 1 << 30),
               kernel("calibrate_l2_resident(uint4 const*)", (16 << 20) / 32,
                      0.95 * (16 << 20) / 32, 1 << 20)};
  return r;
}

TEST(CalibrationCheck, TheKernelsOwnNumbersPass) {
  for (CacheControl cache : {CacheControl::kNone, CacheControl::kAll}) {
    std::vector<CalibrationCheck> checks = check_calibration(kExpected, exact(cache));
    ASSERT_EQ(checks.size(), 6u);
    for (const CalibrationCheck& c : checks) EXPECT_TRUE(c.ok) << c.kernel << " " << c.quantity;
  }
}

TEST(CalibrationCheck, EachWrongCountFailsItsOwnCheck) {
  MetricsResult r = exact(CacheControl::kAll);
  r.kernels[0].values["lts__t_sectors_srcunit_tex_op_read.sum"].value *= 1.02;  // 2% too many
  r.kernels[1].values["lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum"].value = 0;  // no hits
  std::vector<CalibrationCheck> checks = check_calibration(kExpected, r);
  ASSERT_EQ(checks.size(), 6u);
  EXPECT_FALSE(checks[0].ok);  // stream: sectors
  EXPECT_TRUE(checks[1].ok);   // stream: hit rate (0 of 1.02x)
  EXPECT_TRUE(checks[2].ok);   // stream: DRAM
  EXPECT_TRUE(checks[3].ok);   // resident: sectors
  EXPECT_FALSE(checks[4].ok);  // resident: hit rate 0%
  EXPECT_TRUE(checks[5].ok);
}

TEST(CalibrationCheck, DramFromAnEvictedL2MustCoverTheBuffer) {
  MetricsResult r = exact(CacheControl::kAll);
  r.kernels[0].values["dram__bytes_read.sum"].value = 0.5 * (1 << 30);
  EXPECT_FALSE(check_calibration(kExpected, r)[2].ok);
  r.cache_control = CacheControl::kNone;  // caches as found: the buffer may be partly in L2
  EXPECT_TRUE(check_calibration(kExpected, r)[2].ok);
  r.kernels[0].values["dram__bytes_read.sum"].value = 1.1 * (1 << 30);  // more than it reads
  EXPECT_FALSE(check_calibration(kExpected, r)[2].ok);
}

TEST(CalibrationCheck, AMissingKernelOrCounterFails) {
  MetricsResult r = exact(CacheControl::kNone);
  r.kernels.pop_back();
  r.kernels[0].values.erase("dram__bytes_read.sum");
  std::vector<CalibrationCheck> checks = check_calibration(kExpected, r);
  ASSERT_EQ(checks.size(), 6u);
  EXPECT_FALSE(checks[2].ok);
  for (size_t i = 3; i < 6; ++i) EXPECT_FALSE(checks[i].ok) << checks[i].quantity;
}

TEST(CalibrationCheck, TheCountersExistOnHopper) {
#ifndef RAYLAB_HAVE_CUPTI
  GTEST_SKIP() << "raylab was built without CUPTI";
#else
  ChipMetricCheck check = check_metrics_for_chip("GH100", calibration_counters());
  EXPECT_TRUE(check.ok) << check.reason;
#endif
}

TEST(CalibrationWork, SummarySaysWhatTheKernelsRead) {
  // Before prepare() (and in a build without CUDA) the buffers are the default sizes.
  EXPECT_EQ(CalibrationWork().summary(),
            "(32 sweeps over 8x the L2, a quarter-L2 buffer read 1024x)");
}

}  // namespace
}  // namespace raylab
