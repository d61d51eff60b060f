// NVTX ranges in the "raylab" domain. Header-only; compiles to nothing without the NVTX3
// headers, so CPU-only builds need no #ifdef at the call sites.
//
//   raylab::NvtxRange range("render");                      // scoped push/pop
//   raylab::NvtxRange point("point cuda-fixed spheres=1000");
#pragma once

#include <string>

#ifdef RAYLAB_HAVE_NVTX
#include <nvtx3/nvtx3.hpp>
#endif

namespace raylab {

#ifdef RAYLAB_HAVE_NVTX
struct RaylabNvtxDomain {
  static constexpr char const* name{"raylab"};
};

class NvtxRange {
 public:
  explicit NvtxRange(const char* message) : range_{nvtx3::event_attributes{message}} {}
  explicit NvtxRange(const std::string& message) : range_{nvtx3::event_attributes{message}} {}

 private:
  nvtx3::scoped_range_in<RaylabNvtxDomain> range_;
};

inline void nvtx_mark(const std::string& message) {
  nvtx3::mark_in<RaylabNvtxDomain>(nvtx3::event_attributes{message});
}
#else
class NvtxRange {
 public:
  explicit NvtxRange(const char*) {}
  explicit NvtxRange(const std::string&) {}
};
inline void nvtx_mark(const std::string&) {}
#endif

}  // namespace raylab
