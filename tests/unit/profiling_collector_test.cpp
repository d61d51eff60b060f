// The collector's failure paths and the CPU counters, on a machine without a GPU (on a machine
// with one, the no-GPU tests skip; tests/gpu/profiling_metrics_test.cpp covers that side).
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "profiling/activity_trace.h"
#include "profiling/gpu_devices.h"
#include "profiling/metrics_collector.h"
#include "profiling/nvtx.h"

namespace raylab {
namespace {

bool has_gpu() {
  return !query_gpus().devices.empty();
}

TEST(MetricsCollector, NothingRequestedRunsNothing) {
  bool ran = false;
  MetricsResult r = collect_gpu_metrics({}, [&] { ran = true; });
  EXPECT_EQ(r.status, "not requested");
  EXPECT_FALSE(ran);
}

TEST(MetricsCollector, UnknownMetricIsUnavailableAndNamed) {
  bool ran = false;
  MetricsResult r = collect_gpu_metrics({"gld_efficiency", "bogus_metric"}, [&] { ran = true; });
  EXPECT_EQ(r.status, "unavailable");
  EXPECT_NE(r.reason.find("bogus_metric"), std::string::npos) << r.reason;
  EXPECT_FALSE(ran);
}

TEST(MetricsCollector, CacheControlNamesAreNcus) {
  EXPECT_EQ(parse_cache_control("none"), CacheControl::kNone);
  EXPECT_EQ(parse_cache_control("all"), CacheControl::kAll);
  EXPECT_STREQ(to_string(CacheControl::kAll), "all");
  EXPECT_STREQ(to_string(CacheControl::kNone), "none");
  try {
    parse_cache_control("l2");
    FAIL() << "accepted 'l2'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'l2': use none"), std::string::npos) << e.what();
  }
}

TEST(MetricsCollector, NoGpuWithFlushedCachesIsUnavailableToo) {
  if (has_gpu()) GTEST_SKIP() << "a CUDA device is present; this test is for machines without";
  int runs = 0;
  MetricsResult r =
      collect_gpu_metrics({"dram_read_throughput"}, [&] { ++runs; }, {CacheControl::kAll});
  EXPECT_EQ(r.status, "unavailable");
  EXPECT_EQ(runs, 0);
}

TEST(MetricsCollector, NoGpuGivesOneLineReasonWithoutRunningTheWork) {
  if (has_gpu()) GTEST_SKIP() << "a CUDA device is present; this test is for machines without";
  bool ran = false;
  MetricsResult r = collect_gpu_metrics({"paper"}, [&] { ran = true; });
  EXPECT_EQ(r.status, "unavailable");
  EXPECT_FALSE(r.reason.empty());
  EXPECT_EQ(r.reason.find('\n'), std::string::npos) << r.reason;
#ifdef RAYLAB_HAVE_CUPTI
  EXPECT_EQ(r.reason.rfind("no CUDA device", 0), 0u) << r.reason;
#else
  EXPECT_EQ(r.reason, "raylab was built without CUPTI");
#endif
  EXPECT_FALSE(ran);
  nlohmann::json j = to_json(r);
  EXPECT_EQ(j["status"], "unavailable");
  EXPECT_EQ(j["reason"], r.reason);
}

TEST(ActivityTrace, UnavailableWithoutGpuAndHarmless) {
  if (has_gpu()) GTEST_SKIP() << "a CUDA device is present; this test is for machines without";
  ActivityTrace trace;
  EXPECT_FALSE(trace.available());
  EXPECT_FALSE(trace.reason().empty());
  { NvtxRange range("inside an unavailable trace"); }
  EXPECT_TRUE(trace.kernels().empty());
  EXPECT_TRUE(trace.memcpys().empty());
  // A failed trace leaves the NVTX hook alone.
  EXPECT_EQ(nvtx_detail::g_range_hook.load(), nullptr);
}

std::vector<std::string>* g_hook_log = nullptr;
void recording_hook(const char* name) {
  if (g_hook_log) g_hook_log->push_back(name ? std::string("push ") + name : "pop");
}

TEST(NvtxRangeHook, PushesAndPopsInOrderAndStaysBalanced) {
  std::vector<std::string> log;
  g_hook_log = &log;
  {
    NvtxRange before("opened before the hook");  // must not pop through the hook later
    nvtx_detail::g_range_hook.store(&recording_hook);
    {
      NvtxRange outer(std::string(nvtx_names::kRender));
      NvtxRange inner(nvtx_names::kDownload);
    }
    NvtxRange open_at_reset("open when the hook goes");
    nvtx_detail::g_range_hook.store(nullptr);
  }  // open_at_reset pops through the hook it pushed with; `before` does not pop
  g_hook_log = nullptr;
  EXPECT_EQ(log, (std::vector<std::string>{"push render", "push download", "pop", "pop",
                                           "push open when the hook goes", "pop"}));
}

TEST(NvtxRangeNames, PointNameCarriesVariantAndParameters) {
  EXPECT_EQ(point_range_name("cuda-fixed", {{"spheres", "1000"}, {"spp", "5"}}),
            "point cuda-fixed spheres=1000 spp=5");
  EXPECT_EQ(point_range_name("cpu-omp", {}), "point cpu-omp");
}

TEST(CpuCounters, MeasuresWallCpuAndMemory) {
  volatile double sink = 0;
  CpuCounters c = measure_cpu([&] {
    for (int i = 0; i < 5'000'000; ++i) sink = sink + std::sqrt(static_cast<double>(i));
  });
  EXPECT_GT(c.wall_ms, 0);
  EXPECT_GE(c.cpu_time_ms, 0);
  EXPECT_GT(c.peak_rss_bytes, 0);
  if (c.hw_available) {
    EXPECT_GT(c.instructions, 5'000'000u);
    EXPECT_GT(c.cycles, 0u);
    EXPECT_TRUE(c.hw_reason.empty());
  } else {
    EXPECT_NE(c.hw_reason.find("perf_event_open"), std::string::npos) << c.hw_reason;
  }
  nlohmann::json j = to_json(c);
  EXPECT_TRUE(j.contains("cpu_time_ms"));
  EXPECT_TRUE(j.contains("peak_rss_bytes"));
  if (c.hw_available)
    EXPECT_TRUE(j["instructions"].is_number());
  else
    EXPECT_EQ(j["instructions"], "unavailable");
}

TEST(CpuCounters, WorkExceptionsPropagate) {
  EXPECT_THROW(measure_cpu([] { throw std::runtime_error("boom"); }), std::runtime_error);
}

}  // namespace
}  // namespace raylab

namespace raylab {
namespace {

TEST(KernelNames, ShortNamesReadLikeThePapersTables) {
  EXPECT_EQ(short_kernel_name("_ZN6raylab12render_fixedENS_9SceneViewENS_8PixelJobE"),
            "render_fixed");
  EXPECT_EQ(short_kernel_name("render_shared"), "render_shared");
  EXPECT_EQ(short_kernel_name("void raylab::render<5>(raylab::SceneView)"), "render<5>");
  EXPECT_EQ(short_kernel_name("_Z6kernelPf"), "kernel");
  // nvcc's anonymous namespace of a .cu file (cuda_bvh.cu's kernel, as ptxas -v names it).
  EXPECT_EQ(short_kernel_name("_ZN6raylab44_GLOBAL__N__fdacd468_11_cuda_bvh_cu_f77b205210render_"
                              "bvhILj357ELi0EEEvPKNS_9SceneViewENS_8PixelJobENS0_9TileQueueE"),
            "render_bvh<357u, 0>");
  EXPECT_EQ(short_kernel_name("void raylab::(anonymous namespace)::render_iterative<5u>("
                              "raylab::SceneView const*, raylab::PixelJob)"),
            "render_iterative<5u>");
}

}  // namespace
}  // namespace raylab
