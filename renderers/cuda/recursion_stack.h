// Device stack for the recursive kernels. The compiler cannot size a recursive call chain, so
// the stack limit is set from the depth asked for: the kernel's own frame plus one frame per
// level of recursion. A depth the device cannot give stack for fails here, with the numbers.
#pragma once

#include <cuda_runtime.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "renderers/cuda/cuda_check.h"
#include "renderers/renderer.h"

namespace raylab {

// The paper's recursive kernels reached depth 7 on its stack; 16 is ours, far past any sweep.
constexpr uint32_t kMaxRecursiveDepth = 16;
// One Tracer::trace frame is 400 B on sm_90 (ptxas -v, CUDA 13.0); 1024 leaves room for
// compiler changes without a silent stack overflow.
constexpr size_t kRecursionFrameBytes = 1024;

template <typename Kernel>
void set_recursion_stack(const std::string& variant, uint32_t depth, Kernel kernel) {
  cudaFuncAttributes attributes{};
  RAYLAB_CUDA_CHECK(cudaFuncGetAttributes(&attributes, kernel));
  size_t bytes = attributes.localSizeBytes + size_t(depth + 1) * kRecursionFrameBytes;
  // For experiments on the stack itself: RAYLAB_DEVICE_STACK_BYTES overrides the estimate.
  if (const char* override_bytes = std::getenv("RAYLAB_DEVICE_STACK_BYTES"))
    bytes = size_t(std::strtoull(override_bytes, nullptr, 10));
  if (std::getenv("RAYLAB_VERBOSE"))
    std::fprintf(stderr, "%s: kernel local %zu B, device stack set to %zu B per thread\n",
                 variant.c_str(), size_t(attributes.localSizeBytes), bytes);
  cudaError_t err = cudaDeviceSetLimit(cudaLimitStackSize, bytes);
  if (err != cudaSuccess) {
    cudaGetLastError();
    throw UnsupportedScene(variant + ": depth " + std::to_string(depth) + " needs " +
                           std::to_string(bytes) +
                           " bytes of device stack per thread, and the "
                           "device refused (" +
                           cudaGetErrorString(err) + ")");
  }
}

}  // namespace raylab
