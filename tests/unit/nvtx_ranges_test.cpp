// Proves the NVTX ranges are emitted, without a GPU: NVTX loads the recorder library
// (profiling/testing/nvtx_recorder.cpp) named by NVTX_INJECTION64_PATH, which this file sets
// before main, i.e. before the process's first NVTX call.
#include <dlfcn.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <string>
#include <vector>

#include "profiling/nvtx.h"
#include "renderers/registry.h"
#include "renderers/scene/generator.h"

namespace raylab {
namespace {

#if defined(RAYLAB_HAVE_NVTX) && defined(RAYLAB_NVTX_RECORDER_PATH)
#define RAYLAB_NVTX_TESTABLE 1

bool g_injection_set_by_us = false;

__attribute__((constructor)) void point_nvtx_at_the_recorder() {
  if (std::getenv("NVTX_INJECTION64_PATH")) return;  // someone else's tool: leave it
  setenv("NVTX_INJECTION64_PATH", RAYLAB_NVTX_RECORDER_PATH, 1);
  g_injection_set_by_us = true;
}

struct Recorder {
  size_t (*count)() = nullptr;
  size_t (*event)(size_t, char*, size_t) = nullptr;
  void (*clear)() = nullptr;

  std::vector<std::string> events() const {
    std::vector<std::string> out;
    char buffer[512];
    for (size_t i = 0, n = count(); i < n; ++i) {
      event(i, buffer, sizeof buffer);
      out.emplace_back(buffer);
    }
    return out;
  }
  // Pushes and pops only (domain creation and string registration are not ranges).
  std::vector<std::string> ranges() const {
    std::vector<std::string> out;
    for (const std::string& e : events())
      if (e.rfind("push\t", 0) == 0 || e.rfind("pop\t", 0) == 0) out.push_back(e);
    return out;
  }
};

// The recorder as NVTX loaded it, or a reason to skip/fail.
bool get_recorder(Recorder& r, std::string& why) {
  if (!g_injection_set_by_us) {
    why = "NVTX_INJECTION64_PATH was already set by the environment";
    return false;
  }
  nvtx_mark("initialize NVTX");  // NVTX loads its injection library on the first call
  void* handle = dlopen(RAYLAB_NVTX_RECORDER_PATH, RTLD_NOW | RTLD_NOLOAD);
  if (!handle) {
    why = "NVTX did not load " RAYLAB_NVTX_RECORDER_PATH " (build the raylab_nvtx_recorder target)";
    return false;
  }
  r.count = reinterpret_cast<size_t (*)()>(dlsym(handle, "raylab_nvtx_recorder_count"));
  r.event = reinterpret_cast<size_t (*)(size_t, char*, size_t)>(
      dlsym(handle, "raylab_nvtx_recorder_event"));
  r.clear = reinterpret_cast<void (*)()>(dlsym(handle, "raylab_nvtx_recorder_clear"));
  if (!r.count || !r.event || !r.clear) {
    why = "the recorder library lacks its raylab_nvtx_recorder_* functions";
    return false;
  }
  return true;
}

#define REQUIRE_RECORDER(r)                          \
  Recorder r;                                        \
  if (std::string why; !get_recorder(r, why)) {      \
    if (!g_injection_set_by_us) GTEST_SKIP() << why; \
    FAIL() << why;                                   \
  }

TEST(NvtxInjection, RangesArePushedAndPoppedInTheRaylabDomain) {
  REQUIRE_RECORDER(recorder);
  recorder.clear();
  {
    NvtxRange outer(nvtx_names::kPrepare);
    NvtxRange inner(std::string(nvtx_names::kUpload));
  }
  EXPECT_EQ(recorder.ranges(),
            (std::vector<std::string>{"push\traylab\tprepare", "push\traylab\tupload",
                                      "pop\traylab", "pop\traylab"}));
  recorder.clear();
  nvtx_mark("a mark");
  EXPECT_EQ(recorder.events(), std::vector<std::string>{"mark\traylab\ta mark"});
}

bool any_push_containing(const std::vector<std::string>& ranges, const std::string& text) {
  for (const std::string& e : ranges)
    if (e.rfind("push\traylab\t", 0) == 0 && e.find(text) != std::string::npos) return true;
  return false;
}

bool balanced(const std::vector<std::string>& ranges) {
  int depth = 0;
  for (const std::string& e : ranges) {
    depth += e.rfind("push", 0) == 0 ? 1 : -1;
    if (depth < 0) return false;
  }
  return depth == 0;
}

// Every CPU variant marks its prepare (scene build, acceleration structure) and its render.
// CUDA variants are checked the same way on the device (tests/gpu/profiling_metrics_test.cpp).
TEST(NvtxInjection, EveryCpuVariantEmitsPrepareAndRenderRanges) {
  REQUIRE_RECORDER(recorder);
  const Scene scene = generate_paper_scene(20, 1);
  RenderSettings settings;
  settings.width = 16;
  settings.height = 9;
  settings.spp = 1;
  settings.max_depth = 2;
  int checked = 0;
  for (const VariantInfo& info : Registry::instance().variants()) {
    if (info.device != Device::Cpu) continue;
    SCOPED_TRACE(info.name);
    recorder.clear();
    {
      std::unique_ptr<Renderer> renderer = info.create();
      renderer->prepare(scene, settings);
      Image image;
      renderer->render(image);
    }
    const std::vector<std::string> ranges = recorder.ranges();
    EXPECT_TRUE(any_push_containing(ranges, "prepare")) << "no prepare range";
    EXPECT_TRUE(any_push_containing(ranges, "render")) << "no render range";
    EXPECT_TRUE(balanced(ranges));
    ++checked;
  }
  if (checked == 0) GTEST_SKIP() << "no CPU variant registered";
}

#endif  // RAYLAB_HAVE_NVTX && RAYLAB_NVTX_RECORDER_PATH

#ifndef RAYLAB_NVTX_TESTABLE
TEST(NvtxInjection, NeedsTheNvtxHeaders) {
  GTEST_SKIP() << "built without the NVTX3 headers (or without BUILD_TESTING's recorder)";
}
#endif

}  // namespace
}  // namespace raylab
