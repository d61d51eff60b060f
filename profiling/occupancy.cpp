#include "profiling/occupancy.h"

#include <algorithm>
#include <array>
#include <limits>
#include <utility>

namespace raylab {
namespace {

uint32_t round_up(uint32_t v, uint32_t to) {
  return to == 0 ? v : (v + to - 1) / to * to;
}

// The register file is split between the SM's four schedulers (sub-partitions), and a warp's
// registers come from one of them: a warp that does not fit in what is left of one cannot use
// the rest of another, so the count is per sub-partition, as CUDA's occupancy calculator has it.
constexpr uint32_t kSubPartitions = 4;

}  // namespace

Occupancy theoretical_occupancy(const KernelResources& k, const SmLimits& sm) {
  Occupancy o;
  const uint32_t max_warps = sm.max_threads / sm.warp_size;
  const uint32_t warps_per_block = (k.threads_per_block + sm.warp_size - 1) / sm.warp_size;
  if (warps_per_block == 0 || warps_per_block > max_warps) {
    o.limiter = "none";
    return o;
  }
  constexpr uint32_t kUnlimited = std::numeric_limits<uint32_t>::max();
  o.blocks_by_warps = max_warps / warps_per_block;
  o.blocks_by_block_limit = sm.max_blocks;
  if (k.registers_per_thread == 0) {
    o.blocks_by_registers = kUnlimited;
  } else {
    const uint32_t per_warp =
        round_up(k.registers_per_thread * sm.warp_size, sm.register_granularity);
    const uint32_t warps = sm.registers / kSubPartitions / per_warp * kSubPartitions;
    o.blocks_by_registers = warps / warps_per_block;
  }
  const uint32_t shared_per_block =
      round_up(k.shared_bytes_per_block + sm.reserved_shared_per_block, sm.shared_granularity);
  o.blocks_by_shared = shared_per_block == 0 ? kUnlimited : sm.shared_bytes / shared_per_block;

  // In the order a tie is reported: the resource a user would change first.
  const std::array<std::pair<const char*, uint32_t>, 4> limits = {
      {{"registers", o.blocks_by_registers},
       {"shared memory", o.blocks_by_shared},
       {"warps", o.blocks_by_warps},
       {"blocks", o.blocks_by_block_limit}}};
  size_t lowest = 0;
  for (size_t i = 1; i < limits.size(); ++i)
    if (limits[i].second < limits[lowest].second) lowest = i;
  o.active_blocks = limits[lowest].second;
  o.limiter = limits[lowest].first;
  o.active_warps = o.active_blocks * warps_per_block;
  o.occupancy = double(o.active_warps) / max_warps;
  uint32_t next = kUnlimited;
  for (size_t i = 0; i < limits.size(); ++i)
    if (i != lowest) next = std::min(next, limits[i].second);
  o.occupancy_without_limiter = double(std::min(next * warps_per_block, max_warps)) / max_warps;
  return o;
}

nlohmann::json to_json(const Occupancy& o) {
  // A resource the kernel does not use sets no limit: null, not a count.
  auto limit = [](uint32_t blocks) {
    return blocks == std::numeric_limits<uint32_t>::max() ? nlohmann::json(nullptr)
                                                          : nlohmann::json(blocks);
  };
  return {{"active_blocks", o.active_blocks},
          {"active_warps", o.active_warps},
          {"occupancy", o.occupancy},
          {"limiter", o.limiter},
          {"occupancy_without_limiter", o.occupancy_without_limiter},
          {"blocks_by",
           {{"warps", o.blocks_by_warps},
            {"registers", limit(o.blocks_by_registers)},
            {"shared_memory", limit(o.blocks_by_shared)},
            {"blocks", o.blocks_by_block_limit}}}};
}

}  // namespace raylab
