#include <string>

#include "profiling/gpu_devices.h"

namespace raylab {

std::string cuda_version_string(int version) {
  if (version <= 0) return "none";
  return std::to_string(version / 1000) + "." + std::to_string((version % 1000) / 10);
}

#ifndef RAYLAB_HAVE_CUDA
GpuInventory query_gpus() {
  GpuInventory inv;
  inv.reason_none = "raylab was built without CUDA (no nvcc at configure time)";
  return inv;
}
#endif

}  // namespace raylab
