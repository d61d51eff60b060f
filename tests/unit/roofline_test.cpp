// The roofline line: per-ray figures from the frame's rays, the rate from the kernel's own time,
// the nearest limit the most used of issue rate, L2 and DRAM bandwidth; and the "roofline" metric
// group that supplies it.
#include "profiling/roofline.h"

#include <gtest/gtest.h>

#include <cmath>

#include "profiling/metric_catalog.h"

namespace raylab {
namespace {

std::map<std::string, MetricValue> values(double issue, double l2, double dram) {
  return {{"inst_executed", {4.0e9, "count", {}}}, {"l1_bytes", {8.0e9, "bytes", {}}},
          {"l2_bytes", {2.0e9, "bytes", {}}},      {"dram_bytes", {1.0e8, "bytes", {}}},
          {"issue_slots_used", {issue, "%", {}}},  {"l2_pct_of_peak", {l2, "%", {}}},
          {"dram_pct_of_peak", {dram, "%", {}}}};
}

TEST(Roofline, FiguresPerRayAndTheRateFromTheKernelsTime) {
  auto line = roofline_line("render", values(41.5, 12, 0.5), 5.0, 10'000'000);
  ASSERT_TRUE(line);
  EXPECT_DOUBLE_EQ(line->rays_per_second, 2.0e9);  // 1e7 rays in 5 ms
  EXPECT_DOUBLE_EQ(line->warp_instructions_per_ray, 400);
  EXPECT_DOUBLE_EQ(line->l1_bytes_per_ray, 800);
  EXPECT_DOUBLE_EQ(line->l2_bytes_per_ray, 200);
  EXPECT_DOUBLE_EQ(line->dram_bytes_per_ray, 10);
  EXPECT_EQ(line->nearest_limit, "issue rate");
  EXPECT_DOUBLE_EQ(line->nearest_limit_pct, 41.5);
  const std::string text = format_roofline(*line);
  EXPECT_NE(text.find("2 Grays/s | 400 warp inst/ray | L1 800 B/ray"), std::string::npos) << text;
  EXPECT_NE(text.find("400 warp inst/ray"), std::string::npos) << text;
  EXPECT_NE(text.find("L2 200 B/ray"), std::string::npos) << text;
  EXPECT_NE(text.find("nearest limit issue rate (41.5%)"), std::string::npos) << text;
  EXPECT_EQ(to_json(*line)["rays"], 10'000'000);
}

TEST(Roofline, TheNearestLimitIsTheMostUsedResource) {
  EXPECT_EQ(roofline_line("k", values(20, 65, 30), 1, 1)->nearest_limit, "L2 bandwidth");
  EXPECT_EQ(roofline_line("k", values(20, 65, 90), 1, 1)->nearest_limit, "DRAM bandwidth");
  EXPECT_DOUBLE_EQ(roofline_line("k", values(20, 65, 90), 1, 1)->nearest_limit_pct, 90);
}

TEST(Roofline, NoLineWithoutItsCountersRaysOrTime) {
  auto partial = values(40, 10, 1);
  partial.erase("dram_bytes");
  EXPECT_FALSE(roofline_line("k", partial, 5, 100));
  EXPECT_FALSE(roofline_line("k", values(40, 10, 1), 5, 0));  // the calibration: no rays
  EXPECT_FALSE(roofline_line("k", values(40, 10, 1), 0, 100));
  auto nan = values(40, 10, 1);
  nan["l1_bytes"].value = std::nan("");
  EXPECT_FALSE(roofline_line("k", nan, 5, 100));
}

TEST(Roofline, TheMetricGroupIsInTheCatalog) {
  EXPECT_EQ(expand_metric_list("roofline"), roofline_metric_names());
  for (const std::string& name : roofline_metric_names()) EXPECT_TRUE(find_metric(name)) << name;
  const auto both = expand_metric_list("paper,roofline");
  EXPECT_EQ(both.size(), expand_metric_list("paper").size() + roofline_metric_names().size());
}

}  // namespace
}  // namespace raylab
