// DeviceMemory in a build without CUDA: nothing to allocate, so nothing is ever held.
#include "profiling/device_memory.h"

#ifndef RAYLAB_HAVE_CUDA
namespace raylab {

std::string DeviceMemory::allocate(size_t /*bytes*/) {
  return "raylab was built without CUDA (no nvcc at configure time)";
}

void DeviceMemory::release() {
  ptr_ = nullptr;
  bytes_ = 0;
}

}  // namespace raylab
#endif
