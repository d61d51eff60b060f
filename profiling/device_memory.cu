#include <cuda_runtime.h>

#include <string>

#include "profiling/device_memory.h"

namespace raylab {

namespace {
std::string failure(const std::string& what, cudaError_t e) {
  return what + " failed: " + cudaGetErrorName(e) + " (" + cudaGetErrorString(e) + ")";
}
}  // namespace

std::string DeviceMemory::allocate(size_t bytes) {
  release();
  // Sizes under a MiB (a sink word) are named in bytes.
  const std::string size = bytes >= (size_t(1) << 20) ? std::to_string(bytes >> 20) + " MiB"
                                                      : std::to_string(bytes) + " B";
  if (cudaError_t e = cudaMalloc(&ptr_, bytes); e != cudaSuccess) {
    ptr_ = nullptr;
    return failure("cudaMalloc of " + size, e);
  }
  bytes_ = bytes;
  if (cudaError_t e = cudaMemset(ptr_, 0, bytes); e != cudaSuccess)
    return failure("cudaMemset of " + size, e);
  return "";
}

void DeviceMemory::release() {
  if (ptr_) cudaFree(ptr_);
  ptr_ = nullptr;
  bytes_ = 0;
}

}  // namespace raylab
