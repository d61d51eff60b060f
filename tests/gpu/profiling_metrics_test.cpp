// The collector on a real device: each paper CUDA variant profiled with the whole catalog,
// values finite and within their possible ranges, and the paper's findings as checks
// (flop_count_dp > 0 only where doubles leak; shared memory metrics > 0 only for cuda-shared).
// Skips, saying why, without a device or without profiling permission.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include "profiling/activity_trace.h"
#include "profiling/calibration.h"
#include "profiling/gpu_devices.h"
#include "profiling/metric_catalog.h"
#include "profiling/metrics_collector.h"
#include "profiling/roofline.h"
#include "renderers/registry.h"
#include "renderers/scene/generator.h"
#include "renderers/scene/scene_json.h"

namespace raylab {

// gtest names a parameter by this in test listings (else "4-byte object <01-00 00-00>"); found
// by argument-dependent lookup, so in CacheControl's namespace, not the anonymous one.
void PrintTo(CacheControl c, std::ostream* os) {
  *os << to_string(c);
}

namespace {

#define REQUIRE_GPU()                                                                 \
  do {                                                                                \
    GpuInventory gpus = query_gpus();                                                 \
    if (gpus.devices.empty()) GTEST_SKIP() << "no CUDA device: " << gpus.reason_none; \
  } while (0)

// The paper's scene when the file is there, else the paper's generator (1000 spheres).
const Scene& paper_scene() {
  static const Scene scene = [] {
    const std::string file = RAYLAB_SOURCE_DIR "/scenes/paper-benchmark.json";
    if (std::filesystem::exists(file)) return load_scene_file(file);
    return generate_paper_scene(1000, 1);
  }();
  return scene;
}

// Small enough for kernel replay of the whole catalog to take seconds, not minutes.
RenderSettings test_settings() {
  RenderSettings s;
  s.width = 320;
  s.height = 180;
  s.spp = 2;
  s.max_depth = 5;
  s.seed = 1;
  return s;
}

struct Profiled {
  MetricsResult result;
  std::string skip;  // set when the test must skip (variant missing, no permission)
};

Profiled profile_variant(const std::string& name, const std::vector<std::string>& metrics,
                         const CollectOptions& options = {}) {
  Profiled p;
  const VariantInfo* info = Registry::instance().find(name);
  if (!info) {
    p.skip = name + " is not registered in this build";
    return p;
  }
  std::unique_ptr<Renderer> renderer = info->create();
  renderer->prepare(paper_scene(), test_settings());
  Image image;
  renderer->render(image);  // warm-up outside the metrics pass
  p.result = collect_gpu_metrics(
      metrics, [&] { renderer->render(image); }, options);
  if (p.result.status != "ok" &&
      p.result.reason.find("INSUFFICIENT_PRIVILEGES") != std::string::npos)
    p.skip = "profiling not permitted here: " + p.result.reason;
  return p;
}

// By value (a string_view): a reference parameter bound to a temporary made GCC 13 warn that
// the returned reference (into the cache) might dangle (-Wdangling-reference, a false positive).
const Profiled& profiled_all(std::string_view name_view) {
  const std::string name(name_view);
  static std::map<std::string, Profiled> cache;
  auto it = cache.find(name);
  if (it == cache.end()) it = cache.emplace(name, profile_variant(name, {"all"})).first;
  return it->second;
}

#define PROFILE_OR_SKIP(var, name)                 \
  REQUIRE_GPU();                                   \
  const Profiled& var = profiled_all(name);        \
  if (!var.skip.empty()) GTEST_SKIP() << var.skip; \
  ASSERT_EQ(var.result.status, "ok") << var.result.reason

class PaperVariant : public ::testing::TestWithParam<std::string> {};

TEST_P(PaperVariant, EveryCatalogMetricIsFiniteAndInRange) {
  PROFILE_OR_SKIP(p, GetParam());
  const MetricsResult& r = p.result;
  EXPECT_GT(r.passes, 0);
  EXPECT_GT(r.collection_ms, 0);
  ASSERT_FALSE(r.kernels.empty());
  for (const KernelMetrics& k : r.kernels) {
    SCOPED_TRACE(k.name + " launch " + std::to_string(k.launch));
    EXPECT_FALSE(k.name.empty());
    EXPECT_GT(k.duration_ns, 0);
    for (const CatalogMetric& m : metric_catalog()) {
      auto it = k.values.find(m.name);
      ASSERT_NE(it, k.values.end()) << m.name;
      const double v = it->second.value;
      EXPECT_TRUE(std::isfinite(v)) << m.name << " = " << v;
      // Percentages may round a hair past 100.
      const double slack = m.is_percentage ? 1e-6 : 0;
      EXPECT_GE(v, m.min_value - slack) << m.name;
      EXPECT_LE(v, m.max_value + slack) << m.name;
      EXPECT_EQ(it->second.source, m.hw_metrics) << m.name;
    }
  }
  for (const CatalogMetric& m : metric_catalog()) EXPECT_TRUE(r.values.count(m.name)) << m.name;
}

TEST_P(PaperVariant, SharedMemoryMetricsArePositiveOnlyForCudaShared) {
  PROFILE_OR_SKIP(p, GetParam());
  const bool shared = GetParam() == "cuda-shared";
  for (const char* m : {"shared_efficiency", "shared_load_throughput"}) {
    const double v = p.result.values.at(m).value;
    if (shared)
      EXPECT_GT(v, 0) << m;
    else
      EXPECT_EQ(v, 0) << m;
  }
}

TEST_P(PaperVariant, ActivityTraceAttributesKernelsToTheRenderRange) {
  REQUIRE_GPU();
  const VariantInfo* info = Registry::instance().find(GetParam());
  if (!info) GTEST_SKIP() << GetParam() << " is not registered in this build";
  std::unique_ptr<Renderer> renderer = info->create();
  renderer->prepare(paper_scene(), test_settings());
  Image image;
  renderer->render(image);
  ActivityTrace trace;
  ASSERT_TRUE(trace.available()) << trace.reason();
  renderer->render(image);
  std::vector<KernelRecord> kernels = trace.kernels();
  ASSERT_FALSE(kernels.empty());
  for (const KernelRecord& k : kernels) {
    EXPECT_GT(k.end_ns, k.start_ns) << k.name;
    // The launch's set-up as the driver made it: every kernel has registers, and the driver
    // reserves shared memory for each block even when the kernel declares none.
    EXPECT_GT(k.registers_per_thread, 0u) << k.name;
    EXPECT_GT(k.shared_memory_config_bytes, 0u) << k.name;
    EXPECT_NE(k.range.find("render"), std::string::npos)
        << k.name << " ran in range '" << k.range << "'";
  }
  bool download_seen = false;
  for (const MemcpyRecord& m : trace.memcpys()) {
    EXPECT_GT(m.bytes, 0u);
    if (m.kind == "DtoH" && !m.range.empty()) download_seen = true;
  }
  EXPECT_TRUE(download_seen) << "no device-to-host copy attributed to a range";
}

INSTANTIATE_TEST_SUITE_P(Profiling, PaperVariant,
                         ::testing::Values("cuda-baseline", "cuda-fixed", "cuda-iterative",
                                           "cuda-shared"),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& c : n)
                             if (c == '-') c = '_';
                           return n;
                         });

TEST(PaperFindings, DoublesLeakInCudaBaselineOnly) {
  REQUIRE_GPU();
  const Profiled& baseline = profiled_all("cuda-baseline");
  const Profiled& fixed = profiled_all("cuda-fixed");
  if (!baseline.skip.empty()) GTEST_SKIP() << baseline.skip;
  if (!fixed.skip.empty()) GTEST_SKIP() << fixed.skip;
  ASSERT_EQ(baseline.result.status, "ok") << baseline.result.reason;
  ASSERT_EQ(fixed.result.status, "ok") << fixed.result.reason;
  EXPECT_GT(baseline.result.values.at("flop_count_dp").value, 0);
  EXPECT_EQ(fixed.result.values.at("flop_count_dp").value, 0);
}

// The roofline line of the paper's brute-force kernel: it reads every sphere for every ray, so
// bytes at L1 per ray are at least a few spheres' worth, its instructions per ray in the hundreds
// at least, and the shares of the issue rate and bandwidths real percentages.
TEST(PaperFindings, RooflineLineOfCudaFixed) {
  REQUIRE_GPU();
  const Profiled p = profile_variant("cuda-fixed", {"roofline"});
  if (!p.skip.empty()) GTEST_SKIP() << p.skip;
  ASSERT_EQ(p.result.status, "ok") << p.result.reason;
  std::unique_ptr<Renderer> renderer = Registry::instance().get("cuda-fixed").create();
  renderer->prepare(paper_scene(), test_settings());
  Image image;
  renderer->render(image);
  const RenderStats stats = renderer->render(image);
  ASSERT_GT(stats.rays, 0u);
  ASSERT_GT(stats.kernel_ms, 0);
  const auto line = roofline_line("frame", p.result.values, stats.kernel_ms, stats.rays);
  ASSERT_TRUE(line) << "roofline metrics missing from the collector's values";
  EXPECT_GT(line->warp_instructions_per_ray, 100) << format_roofline(*line);
  EXPECT_GT(line->l1_bytes_per_ray, 16 * 4) << format_roofline(*line);
  EXPECT_GT(line->issue_slots_used_pct, 0) << format_roofline(*line);
  EXPECT_LE(line->issue_slots_used_pct, 100) << format_roofline(*line);
  EXPECT_LE(line->l2_pct_of_peak, 100) << format_roofline(*line);
  EXPECT_LE(line->dram_pct_of_peak, 100) << format_roofline(*line);
  std::printf("cuda-fixed roofline: %s\n", format_roofline(*line).c_str());
}

TEST(CollectorFailures, UnsupportedHardwareMetricIsNamed) {
  REQUIRE_GPU();
  Profiled p = profile_variant("cuda-fixed", {"smsp__no_such_counter.sum"});
  if (!p.skip.empty()) GTEST_SKIP() << p.skip;
  EXPECT_EQ(p.result.status, "unavailable");
  EXPECT_NE(p.result.reason.find("smsp__no_such_counter.sum"), std::string::npos)
      << p.result.reason;
}

TEST(CollectorFailures, PaperListMatchesTheCatalogsPassCount) {
  REQUIRE_GPU();
  Profiled p = profile_variant("cuda-fixed", {"paper"});
  if (!p.skip.empty()) GTEST_SKIP() << p.skip;
  ASSERT_EQ(p.result.status, "ok") << p.result.reason;
  ChipMetricCheck host = check_metrics_for_chip("GH100", {"paper"});
  const std::string gpu = query_gpus().devices.front().name;
  if (host.ok && (gpu.find("H100") != std::string::npos || gpu.find("H200") != std::string::npos)) {
    EXPECT_EQ(p.result.passes, host.passes);
  }
  EXPECT_EQ(p.result.values.size(), expand_metric_list("paper").size());
}

// Cache control "all" re-runs the frame once per pass (user replay) with L2 evicted before each.
// Counts that do not depend on caches must equal kernel replay's, launch for launch; cuda-bvh's
// persistent warps (an atomic tile counter reset per frame) must replay as well.
class ProfilingCacheControl : public ::testing::TestWithParam<std::string> {};

TEST_P(ProfilingCacheControl, UserReplayCountsEqualKernelReplays) {
  REQUIRE_GPU();
  const std::vector<std::string> metrics = {"inst_executed", "flop_count_sp", "divergent_branch",
                                            "dram_read_throughput", "l2_tex_read_hit_rate"};
  Profiled kernel_replay = profile_variant(GetParam(), metrics);
  if (!kernel_replay.skip.empty()) GTEST_SKIP() << kernel_replay.skip;
  Profiled user_replay = profile_variant(GetParam(), metrics, {CacheControl::kAll});
  ASSERT_EQ(kernel_replay.result.status, "ok") << kernel_replay.result.reason;
  ASSERT_EQ(user_replay.result.status, "ok") << user_replay.result.reason;
  const MetricsResult& k = kernel_replay.result;
  const MetricsResult& u = user_replay.result;
  EXPECT_EQ(k.cache_control, CacheControl::kNone);
  EXPECT_EQ(u.cache_control, CacheControl::kAll);
  EXPECT_TRUE(u.reason.empty()) << u.reason;
  EXPECT_EQ(u.passes, k.passes);  // user replay counts the passes it ran; kernel replay plans
  ASSERT_EQ(u.kernels.size(), k.kernels.size());
  for (size_t i = 0; i < k.kernels.size(); ++i) {
    SCOPED_TRACE(k.kernels[i].name + " launch " + std::to_string(i));
    EXPECT_EQ(u.kernels[i].name, k.kernels[i].name);
    for (const char* m : {"inst_executed", "flop_count_sp", "divergent_branch"})
      EXPECT_EQ(u.kernels[i].values.at(m).value, k.kernels[i].values.at(m).value) << m;
    // No upper bound on the hit rate here: from a cold L2, cuda-fixed at this size read 108% on
    // the H100 (ee9ec93). NVIDIA attributes readings past 100 to hits and lookups counted in
    // different passes, or to other L2 clients; scripts/probes/probe-l2-clients.sh splits them.
    EXPECT_GE(u.kernels[i].values.at("l2_tex_read_hit_rate").value, 0);
    // From a flushed L2 the kernel must fetch at least its scene from DRAM.
    EXPECT_GT(u.kernels[i].values.at("dram_read_throughput").value, 0);
  }
  nlohmann::json j = to_json(u);
  EXPECT_EQ(j["cache_control"], "all");
  EXPECT_EQ(j["replay"], "user");
}

INSTANTIATE_TEST_SUITE_P(Variants, ProfilingCacheControl,
                         ::testing::Values("cuda-fixed", "cuda-shared", "cuda-bvh"),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& c : n)
                             if (c == '-') c = '_';
                           return n;
                         });

// The collector's L2 and DRAM counters against two kernels whose traffic follows from their
// code: exact L2 read sector counts, the resident buffer's hits, and from an evicted L2 the
// buffers' size in DRAM reads. This checks the counting itself, where the paper kernels'
// cache counts depend also on where their memory lies.
class Calibration : public ::testing::TestWithParam<CacheControl> {};

TEST_P(Calibration, CollectorCountsMatchTheKernelsTraffic) {
  REQUIRE_GPU();
  CalibrationWork work;
  ASSERT_EQ(work.prepare(), "");
  work.run();  // warm-up outside the metrics pass
  std::vector<std::string> metrics = calibration_counters();
  metrics.push_back("l2_tex_read_hit_rate");
  MetricsResult r = collect_gpu_metrics(metrics, [&] { work.run(); }, {GetParam()});
  if (r.status != "ok" && r.reason.find("INSUFFICIENT_PRIVILEGES") != std::string::npos)
    GTEST_SKIP() << "profiling not permitted here: " << r.reason;
  ASSERT_EQ(r.status, "ok") << r.reason;
  ASSERT_EQ(r.kernels.size(), 2u);
  const std::vector<CalibrationCheck> checks = check_calibration(work.expectations(), r);
  ASSERT_EQ(checks.size(), 6u);
  for (const CalibrationCheck& c : checks)
    EXPECT_TRUE(c.ok) << c.kernel << " " << c.quantity << ": " << c.measured << " not in [" << c.low
                      << ", " << c.high << "]";
}

INSTANTIATE_TEST_SUITE_P(Profiling, Calibration,
                         ::testing::Values(CacheControl::kNone, CacheControl::kAll),
                         [](const auto& info) { return std::string(to_string(info.param)); });

}  // namespace
}  // namespace raylab
