// The metric catalog and its formula evaluation: host-only, no GPU needed.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <stdexcept>

#include "profiling/metric_catalog.h"
#include "profiling/metrics_collector.h"

namespace raylab {
namespace {

// Every hardware metric of `m` set to `value`.
std::map<std::string, double> all_hw(const CatalogMetric& m, double value) {
  std::map<std::string, double> v;
  for (const std::string& h : m.hw_metrics) v[h] = value;
  return v;
}

TEST(MetricCatalog, HasEveryMetricTheIssueNames) {
  for (const char* name : {"gld_throughput",
                           "gld_efficiency",
                           "gst_throughput",
                           "gst_efficiency",
                           "shared_efficiency",
                           "shared_load_throughput",
                           "shared_store_throughput",
                           "branch_efficiency",
                           "divergent_branch",
                           "flop_count_dp",
                           "flop_count_sp",
                           "achieved_occupancy",
                           "warp_execution_efficiency",
                           "ipc",
                           "dram_read_throughput",
                           "l2_tex_hit_rate",
                           "local_load_transactions",
                           "local_store_transactions",
                           "shared_ld_bank_conflict",
                           "shared_st_bank_conflict"}) {
    EXPECT_NE(find_metric(name), nullptr) << name;
  }
  EXPECT_EQ(find_metric("no_such_metric"), nullptr);
}

TEST(MetricCatalog, EntriesAreCompleteAndConsistent) {
  std::set<std::string> names;
  for (const CatalogMetric& m : metric_catalog()) {
    SCOPED_TRACE(m.name);
    EXPECT_TRUE(names.insert(m.name).second) << "duplicate";
    EXPECT_FALSE(m.description.empty());
    EXPECT_FALSE(m.unit.empty());
    ASSERT_FALSE(m.hw_metrics.empty());
    EXPECT_FALSE(m.formula.empty());
    for (const std::string& h : m.hw_metrics) {
      EXPECT_TRUE(is_raw_hw_metric_name(h)) << h;
      EXPECT_NE(m.formula.find(h), std::string::npos) << h << " not in the formula";
    }
    EXPECT_LE(m.min_value, m.max_value);
    if (m.is_percentage) {
      EXPECT_EQ(m.unit, "%");
      EXPECT_EQ(m.min_value, 0);
      // Load efficiency counts requested bytes, which a warp's broadcast loads can make exceed
      // the bytes transferred (160% measured on H100); every other percentage stops at 100.
      if (m.name == "gld_efficiency")
        EXPECT_EQ(m.max_value, std::numeric_limits<double>::infinity()) << m.name;
      else
        EXPECT_EQ(m.max_value, 100) << m.name;
    }
    // The formula uses exactly its hardware metrics: evaluable with them, not without one.
    EXPECT_NO_THROW(evaluate_metric(m, all_hw(m, 1.0)));
    for (const std::string& h : m.hw_metrics) {
      auto missing = all_hw(m, 1.0);
      missing.erase(h);
      EXPECT_THROW(evaluate_metric(m, missing), std::invalid_argument) << h;
    }
  }
}

TEST(MetricCatalog, DirectMetricsPassTheHardwareValueThrough) {
  const CatalogMetric* m = find_metric("gld_efficiency");
  ASSERT_NE(m, nullptr);
  EXPECT_EQ(m->hw_metrics, std::vector<std::string>{
                               "smsp__sass_average_data_bytes_per_sector_mem_global_op_ld.pct"});
  EXPECT_DOUBLE_EQ(evaluate_metric(*m, all_hw(*m, 18.19)), 18.19);
  EXPECT_TRUE(m->is_percentage);
}

TEST(MetricCatalog, FlopCountCountsFmaTwice) {
  for (const char* name : {"flop_count_dp", "flop_count_sp"}) {
    const CatalogMetric* m = find_metric(name);
    ASSERT_NE(m, nullptr);
    ASSERT_EQ(m->hw_metrics.size(), 3u);
    std::map<std::string, double> v;
    for (const std::string& h : m->hw_metrics)
      v[h] = h.find("add") != std::string::npos   ? 10
             : h.find("mul") != std::string::npos ? 100
                                                  : 1000;
    EXPECT_DOUBLE_EQ(evaluate_metric(*m, v), 10 + 100 + 2 * 1000) << name;
  }
  const CatalogMetric* dp = find_metric("flop_count_dp");
  EXPECT_NE(dp->formula.find("dfma"), std::string::npos);
}

TEST(MetricCatalog, FormulaEvaluatorHandlesArithmetic) {
  CatalogMetric m;
  m.name = "test";
  m.formula = "(a__x.sum + 2 * b__y.sum) / c__z.sum - 1.5";
  std::map<std::string, double> v = {{"a__x.sum", 4}, {"b__y.sum", 3}, {"c__z.sum", 2}};
  EXPECT_DOUBLE_EQ(evaluate_metric(m, v), (4 + 6) / 2.0 - 1.5);
  v["c__z.sum"] = 0;  // a ratio of empty counters is 0, as Perfworks reports it
  EXPECT_DOUBLE_EQ(evaluate_metric(m, v), -1.5);
  m.formula = "a__x.sum +";
  EXPECT_THROW(evaluate_metric(m, v), std::invalid_argument);
  m.formula = "(a__x.sum";
  EXPECT_THROW(evaluate_metric(m, v), std::invalid_argument);
  m.formula = "a__x.sum $ 2";
  EXPECT_THROW(evaluate_metric(m, v), std::invalid_argument);
}

TEST(MetricCatalog, PaperListIsTable1PlusFlopsAndBranches) {
  std::vector<std::string> paper = expand_metric_list("paper");
  std::set<std::string> got(paper.begin(), paper.end());
  EXPECT_EQ(got, (std::set<std::string>{"shared_efficiency", "shared_load_throughput",
                                        "gld_efficiency", "gld_throughput", "flop_count_dp",
                                        "branch_efficiency", "divergent_branch"}));
  EXPECT_EQ(paper.front(), "shared_efficiency");  // Table 1's order
}

TEST(MetricCatalog, AllIsTheCatalog) {
  EXPECT_EQ(expand_metric_list("all").size(), metric_catalog().size());
  EXPECT_EQ(expand_metric_list(" all ").size(), metric_catalog().size());
}

TEST(MetricCatalog, CommaListsAcceptCatalogAndRawNames) {
  auto list = expand_metric_list("gld_efficiency, smsp__inst_executed.sum,gld_efficiency");
  EXPECT_EQ(list, (std::vector<std::string>{"gld_efficiency", "smsp__inst_executed.sum"}));
  CatalogMetric raw = resolve_metric("smsp__inst_executed.sum");
  EXPECT_EQ(raw.hw_metrics, std::vector<std::string>{"smsp__inst_executed.sum"});
  EXPECT_DOUBLE_EQ(evaluate_metric(raw, {{"smsp__inst_executed.sum", 42}}), 42);
  EXPECT_TRUE(resolve_metric("lts__t_sector_hit_rate.pct").is_percentage);
}

TEST(MetricCatalog, UnknownMetricIsNamedInTheError) {
  try {
    expand_metric_list("gld_efficiency,gld_efficency");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("gld_efficency"), std::string::npos) << e.what();
  }
  EXPECT_THROW(expand_metric_list(""), std::invalid_argument);
  EXPECT_THROW(expand_metric_list(" , "), std::invalid_argument);
  EXPECT_THROW(expand_metric_list("Not_A_Metric"), std::invalid_argument);
}

TEST(MetricCatalog, RawNameShape) {
  EXPECT_TRUE(is_raw_hw_metric_name("smsp__inst_executed.sum"));
  EXPECT_TRUE(is_raw_hw_metric_name("dram__bytes_read.sum.per_second"));
  EXPECT_FALSE(is_raw_hw_metric_name("gld_efficiency"));
  EXPECT_FALSE(is_raw_hw_metric_name("__x"));
  EXPECT_FALSE(is_raw_hw_metric_name("a__"));
  EXPECT_FALSE(is_raw_hw_metric_name("a__b; rm -rf"));
  EXPECT_FALSE(is_raw_hw_metric_name("a__b."));
}

TEST(MetricCatalog, HardwareListIsTheSortedUnion) {
  auto hw = hw_metrics_for({"flop_count_dp", "flop_count_dp", "gld_efficiency"});
  EXPECT_EQ(hw.size(), 4u);
  EXPECT_TRUE(std::is_sorted(hw.begin(), hw.end()));
}

TEST(MetricCatalog, AdditiveOnlyForCounts) {
  EXPECT_TRUE(metric_is_additive(*find_metric("flop_count_dp")));
  EXPECT_TRUE(metric_is_additive(*find_metric("divergent_branch")));
  EXPECT_TRUE(metric_is_additive(*find_metric("local_load_transactions")));
  EXPECT_FALSE(metric_is_additive(*find_metric("gld_efficiency")));
  EXPECT_FALSE(metric_is_additive(*find_metric("gld_throughput")));
  EXPECT_FALSE(metric_is_additive(*find_metric("ipc")));
  EXPECT_TRUE(metric_is_additive(resolve_metric("smsp__inst_executed.sum")));
  EXPECT_FALSE(metric_is_additive(resolve_metric("smsp__inst_executed.avg.per_cycle_active")));
}

TEST(MetricAggregation, SumsCountsAndWeighsRatesByDuration) {
  KernelMetrics a, b;
  a.name = "render";
  a.duration_ns = 1000;
  a.values["flop_count_dp"] = {10, "flop", {}};
  a.values["gld_efficiency"] = {20, "%", {}};
  b.name = "render";
  b.launch = 1;
  b.duration_ns = 3000;
  b.values["flop_count_dp"] = {5, "flop", {}};
  b.values["gld_efficiency"] = {40, "%", {}};
  auto v = aggregate_metric_values({a, b});
  EXPECT_DOUBLE_EQ(v["flop_count_dp"].value, 15);
  EXPECT_DOUBLE_EQ(v["gld_efficiency"].value, (20 * 1000 + 40 * 3000) / 4000.0);
  EXPECT_EQ(v["gld_efficiency"].unit, "%");
  a.duration_ns = b.duration_ns = 0;  // no durations: a plain mean
  EXPECT_DOUBLE_EQ(aggregate_metric_values({a, b})["gld_efficiency"].value, 30);
}

TEST(MetricsJson, FollowsTheResultsSchema) {
  MetricsResult r;
  r.status = "ok";
  r.passes = 5;
  KernelMetrics k;
  k.name = "render_fixed";
  k.values["gld_efficiency"] = {
      18.2, "%", {"smsp__sass_average_data_bytes_per_sector_mem_global_op_ld.pct"}};
  r.kernels.push_back(k);
  r.values = aggregate_metric_values(r.kernels);
  nlohmann::json j = to_json(r);
  EXPECT_EQ(j["status"], "ok");
  EXPECT_EQ(j["passes"], 5);
  EXPECT_EQ(j["kernels"][0]["name"], "render_fixed");
  EXPECT_EQ(j["kernels"][0]["launch"], 0);
  EXPECT_DOUBLE_EQ(j["kernels"][0]["values"]["gld_efficiency"]["value"].get<double>(), 18.2);
  EXPECT_EQ(j["values"]["gld_efficiency"]["unit"], "%");
  EXPECT_EQ(j["values"]["gld_efficiency"]["source"][0],
            "smsp__sass_average_data_bytes_per_sector_mem_global_op_ld.pct");

  MetricsResult none;
  EXPECT_EQ(to_json(none)["status"], "not requested");
  MetricsResult bad;
  bad.status = "unavailable";
  bad.reason = "no CUDA device: no driver";
  EXPECT_EQ(to_json(bad)["reason"], "no CUDA device: no driver");
  EXPECT_FALSE(to_json(bad).contains("kernels"));
}

// The CUPTI host API needs no GPU: every catalog metric must exist on the chips we measure on.
TEST(MetricCatalog, EveryHardwareMetricIsValidOnHopper) {
#ifndef RAYLAB_HAVE_CUPTI
  GTEST_SKIP() << "raylab was built without CUPTI";
#else
  ChipMetricCheck all = check_metrics_for_chip("GH100", {"all"});
  ASSERT_TRUE(all.ok) << all.reason;
  EXPECT_GT(all.passes, 1);
  EXPECT_GT(all.config_image_bytes, 0u);
  for (const std::string& h : hw_metrics_for(expand_metric_list("all")))
    EXPECT_TRUE(all.units.count(h)) << h;
  ChipMetricCheck paper = check_metrics_for_chip("GH100", {"paper"});
  ASSERT_TRUE(paper.ok) << paper.reason;
  EXPECT_LE(paper.passes, all.passes);
  ChipMetricCheck bad = check_metrics_for_chip("GH100", {"smsp__no_such_counter.sum"});
  EXPECT_FALSE(bad.ok);
  EXPECT_NE(bad.reason.find("smsp__no_such_counter.sum"), std::string::npos) << bad.reason;
#endif
}

// The probe scripts hand their metric lists to both raylab and ncu on the device; a name that
// GH100 does not have would waste a device call, so it fails here.
TEST(MetricCatalog, TheProbeScriptsMetricsExistOnHopper) {
#ifndef RAYLAB_HAVE_CUPTI
  GTEST_SKIP() << "raylab was built without CUPTI";
#else
  for (const char* list : {"l2-client-metrics.txt", "l2-layout-metrics.txt"}) {
    std::ifstream in(std::string(RAYLAB_SOURCE_DIR "/scripts/probes/") + list);
    ASSERT_TRUE(in) << "scripts/probes/" << list << " missing";
    std::vector<std::string> names;
    for (std::string line; std::getline(in, line);)
      if (!line.empty() && line[0] != '#') names.push_back(line);
    ASSERT_GE(names.size(), 5u) << list;
    for (const std::string& n : names) {
      ChipMetricCheck check = check_metrics_for_chip("GH100", {n});
      EXPECT_TRUE(check.ok) << list << ": " << n << ": " << check.reason;
    }
  }
#endif
}

}  // namespace
}  // namespace raylab
