// Zeroed device memory owned by headers that code built without CUDA includes (calibration.h,
// l2_flush.h), where the renderers' DeviceBuffer<T> cannot go: it needs cuda_runtime.h. Freed
// on every path; neither copied nor moved. Built without CUDA, allocate() fails with the reason.
#pragma once

#include <cstddef>
#include <string>

namespace raylab {

class DeviceMemory {
 public:
  DeviceMemory() = default;
  ~DeviceMemory() { release(); }
  DeviceMemory(const DeviceMemory&) = delete;
  DeviceMemory& operator=(const DeviceMemory&) = delete;

  // Frees what was held, then allocates `bytes` on the current device and zeroes them:
  // "" or the one-line reason ("cudaMalloc of 200 MiB failed: cudaErrorMemoryAllocation (...)").
  std::string allocate(size_t bytes);
  void release();
  void* get() const { return ptr_; }
  size_t bytes() const { return bytes_; }

 private:
  void* ptr_ = nullptr;
  size_t bytes_ = 0;
};

}  // namespace raylab
