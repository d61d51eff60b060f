// NVTX ranges in the "raylab" domain. Header-only; compiles to nothing without the NVTX3
// headers, so CPU-only builds need no #ifdef at the call sites.
//
//   raylab::NvtxRange range(raylab::nvtx_names::kRender);     // scoped push/pop
//   raylab::NvtxRange point(raylab::point_range_name("cuda-fixed", {{"spheres", "1000"}}));
//
// While a raylab::ActivityTrace (profiling/activity_trace.h) is alive, each range also pushes a
// CUPTI external correlation id mapped to its name, so kernel and memcpy records can be
// attributed to the innermost range without NVTX injection (which needs an environment variable
// set before the first NVTX call). The hook is a process-wide atomic pointer set by the trace:
// one relaxed load per range otherwise, and this header includes no CUDA or CUPTI header.
#pragma once

#include <atomic>
#include <string>
#include <utility>
#include <vector>

#ifdef RAYLAB_HAVE_NVTX
#include <nvtx3/nvtx3.hpp>
#endif

namespace raylab {

// The range names every variant uses, so profiles of different variants line up.
namespace nvtx_names {
inline constexpr const char* kSceneBuild = "scene build";    // loading or generating the scene
inline constexpr const char* kPrepare = "prepare";           // Renderer::prepare as a whole
inline constexpr const char* kAccelBuild = "accel build";    // BVH or grid construction
inline constexpr const char* kUpload = "upload";             // host -> device copies
inline constexpr const char* kRender = "render";             // Renderer::render: the timed frame
inline constexpr const char* kDownload = "download";         // device -> host copies of the image
inline constexpr const char* kMetricsPass = "metrics pass";  // replayed, never timed
inline constexpr const char* kCalibration = "calibration";   // raylab profile --calibration
}  // namespace nvtx_names

// "point cuda-fixed spheres=1000 spp=5": the range around one experiment point.
inline std::string point_range_name(
    const std::string& variant, const std::vector<std::pair<std::string, std::string>>& params) {
  std::string name = "point " + variant;
  for (const auto& [key, value] : params) name += " " + key + "=" + value;
  return name;
}

namespace nvtx_detail {
// Called with the range name on push and nullptr on pop. Set by ActivityTrace.
using RangeHook = void (*)(const char* name_or_null_for_pop);
inline std::atomic<RangeHook> g_range_hook{nullptr};

// Remembers the hook it pushed with, so a trace that starts or ends while a range is open never
// sees an unbalanced pop.
class HookedRange {
 public:
  explicit HookedRange(const char* name) : hook_(g_range_hook.load(std::memory_order_acquire)) {
    if (hook_) hook_(name);
  }
  ~HookedRange() {
    if (hook_) hook_(nullptr);
  }
  HookedRange(const HookedRange&) = delete;
  HookedRange& operator=(const HookedRange&) = delete;

 private:
  RangeHook hook_;
};
}  // namespace nvtx_detail

#ifdef RAYLAB_HAVE_NVTX
struct RaylabNvtxDomain {
  static constexpr char const* name{"raylab"};
};

class NvtxRange {
 public:
  explicit NvtxRange(const char* message)
      : hooked_(message), range_{nvtx3::event_attributes{message}} {}
  explicit NvtxRange(const std::string& message)
      : hooked_(message.c_str()), range_{nvtx3::event_attributes{message}} {}

 private:
  nvtx_detail::HookedRange hooked_;  // declared first: pushed before, popped after the NVTX range
  nvtx3::scoped_range_in<RaylabNvtxDomain> range_;
};

inline void nvtx_mark(const std::string& message) {
  nvtx3::mark_in<RaylabNvtxDomain>(nvtx3::event_attributes{message});
}
#else
class NvtxRange {
 public:
  explicit NvtxRange(const char* message) : hooked_(message) {}
  explicit NvtxRange(const std::string& message) : hooked_(message.c_str()) {}

 private:
  nvtx_detail::HookedRange hooked_;
};
inline void nvtx_mark(const std::string&) {}
#endif

}  // namespace raylab
