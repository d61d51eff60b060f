// Evicts the GPU's L2 cache before a metrics pass, so that DRAM reads and L2 hit rates measure
// the kernel from a known cache state (what ncu --cache-control all does with its own driver
// hook; CUDA has no public L2 invalidate). It reads a buffer several times the L2's size, so the
// lines left behind are clean and unrelated to the profiled work. Built without CUDA, it fails.
#pragma once

#include <cstddef>
#include <string>

#include "profiling/device_memory.h"

namespace raylab {

class L2Flusher {
 public:
  // Allocates the eviction buffer on the current device; returns "" or the one-line reason.
  std::string prepare();
  // Reads the whole buffer and waits for it; returns "" or the one-line reason.
  std::string flush();
  size_t buffer_bytes() const { return buffer_.bytes(); }

 private:
  DeviceMemory buffer_;
  DeviceMemory sink_;  // one word
};

}  // namespace raylab
