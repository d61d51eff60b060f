// A kernel's theoretical occupancy and what limits it, from its launch (block size, shared
// memory) and its resources (registers per thread), by the rules of the CUDA occupancy
// calculator: each limit is the number of blocks one SM can hold by that resource alone, and the
// smallest limit wins. CUDA-free, so the advisor's occupancy cause is tested without a GPU; the
// collector records CUDA's own answer (cuOccupancyMaxActiveBlocksPerMultiprocessor) beside it.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

namespace raylab {

// What one SM offers (cudaDeviceProp's names); the defaults are sm_90's.
struct SmLimits {
  uint32_t max_threads = 2048;
  uint32_t max_blocks = 32;
  uint32_t registers = 65536;
  uint32_t register_granularity = 256;  // registers are allocated per warp, in these units
  uint32_t max_registers_per_thread = 255;
  uint32_t shared_bytes = 233472;             // the largest carve-out (228 KiB)
  uint32_t reserved_shared_per_block = 1024;  // the runtime's own share of each block
  uint32_t shared_granularity = 128;
  uint32_t warp_size = 32;
};

struct KernelResources {
  uint32_t threads_per_block = 0;
  uint32_t registers_per_thread = 0;
  uint32_t shared_bytes_per_block = 0;  // static plus dynamic
};

struct Occupancy {
  // Blocks per SM by each resource alone; UINT32_MAX where the kernel uses none of it.
  uint32_t blocks_by_warps = 0, blocks_by_registers = 0, blocks_by_shared = 0,
           blocks_by_block_limit = 0;
  uint32_t active_blocks = 0;  // the smallest of the four
  uint32_t active_warps = 0;
  double occupancy = 0;  // active warps over the SM's maximum
  // "warps", "registers", "shared memory" or "blocks": the resource that sets active_blocks
  // (the first in that order when two tie); "none" for an empty launch.
  std::string limiter;
  // The occupancy with the limiter relaxed to the next limit: what freeing it would allow.
  double occupancy_without_limiter = 0;
};

Occupancy theoretical_occupancy(const KernelResources& k, const SmLimits& sm = SmLimits{});

nlohmann::json to_json(const Occupancy& o);

}  // namespace raylab
