#include <cstdio>
#include <string>

#include "profiling/gpu_devices.h"

namespace raylab {

std::string cuda_version_string(int version) {
  if (version <= 0) return "none";
  return std::to_string(version / 1000) + "." + std::to_string((version % 1000) / 10);
}

std::string format_gpu_uuid(const unsigned char bytes[16]) {
  std::string text = "GPU-";
  for (int i = 0; i < 16; ++i) {
    if (i == 4 || i == 6 || i == 8 || i == 10) text += '-';
    char hex[3];
    std::snprintf(hex, sizeof(hex), "%02x", unsigned(bytes[i]));
    text += hex;
  }
  return text;
}

#ifndef RAYLAB_HAVE_CUDA
GpuInventory query_gpus() {
  GpuInventory inv;
  inv.reason_none = "raylab was built without CUDA (no nvcc at configure time)";
  return inv;
}
#endif

}  // namespace raylab
