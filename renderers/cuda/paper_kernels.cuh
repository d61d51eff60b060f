// Helpers shared by the paper's CUDA kernels: one thread per pixel on 8 x 8 blocks (the paper's
// launch shape), and a per-thread ray count added to the global counter once per thread.
#pragma once

#include "renderers/core/tracer.h"
#include "renderers/cuda/cuda_renderer.h"

namespace raylab {

constexpr int kPaperBlockSide = 8;

struct PixelJob {
  uint32_t width, height, spp, max_depth;
  uint64_t seed;
  DevicePixel* framebuffer;
  unsigned long long* ray_counter;
};

inline dim3 paper_grid(uint32_t width, uint32_t height) {
  return dim3((width + kPaperBlockSide - 1) / kPaperBlockSide,
              (height + kPaperBlockSide - 1) / kPaperBlockSide);
}
inline dim3 paper_block() {
  return dim3(kPaperBlockSide, kPaperBlockSide);
}

__device__ inline void add_rays(unsigned long long* counter, uint64_t rays) {
  atomicAdd(counter, static_cast<unsigned long long>(rays));
}

}  // namespace raylab
