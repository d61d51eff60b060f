// Theoretical occupancy and its limiter by the occupancy calculator's rules (sm_90's limits);
// the device run checks the same kernels against cuOccupancyMaxActiveBlocksPerMultiprocessor.
#include "profiling/occupancy.h"

#include <gtest/gtest.h>

namespace raylab {
namespace {

TEST(Occupancy, RegistersLimitAKernelOf128RegistersTo8BlocksOf64Threads) {
  // 128 x 32 = 4096 registers a warp, 16 warps in the 64 Ki register file.
  const Occupancy o = theoretical_occupancy({64, 128, 0});
  EXPECT_EQ(o.blocks_by_registers, 8u);
  EXPECT_EQ(o.blocks_by_warps, 32u);
  EXPECT_EQ(o.blocks_by_shared, 228u);  // the runtime's 1 KiB a block
  EXPECT_EQ(o.blocks_by_block_limit, 32u);
  EXPECT_EQ(o.active_blocks, 8u);
  EXPECT_EQ(o.active_warps, 16u);
  EXPECT_EQ(o.limiter, "registers");
  EXPECT_DOUBLE_EQ(o.occupancy, 0.25);
  EXPECT_DOUBLE_EQ(o.occupancy_without_limiter, 1.0);  // 32 blocks of 2 warps
}

TEST(Occupancy, RegistersAreCountedPerSubPartition) {
  // 80 registers: 2560 a warp; 16 Ki per scheduler hold 6 warps (not 6.4), so 24 one-warp
  // blocks, where dividing the whole file would give 25.
  const Occupancy o = theoretical_occupancy({32, 80, 0});
  EXPECT_EQ(o.blocks_by_registers, 24u);
  // Registers are allocated in units of 256 a warp: 65 registers take 72's.
  EXPECT_EQ(theoretical_occupancy({32, 65, 0}).blocks_by_registers,
            theoretical_occupancy({32, 72, 0}).blocks_by_registers);
}

TEST(Occupancy, ATieIsReportedAsTheResourceAUserWouldChangeFirst) {
  const Occupancy o = theoretical_occupancy({256, 32, 0});
  EXPECT_EQ(o.blocks_by_registers, 8u);
  EXPECT_EQ(o.blocks_by_warps, 8u);
  EXPECT_EQ(o.limiter, "registers");
  EXPECT_DOUBLE_EQ(o.occupancy, 1.0);
}

TEST(Occupancy, SharedMemoryLimitsWithTheRuntimesReservePerBlock) {
  // 48 KiB + 1 KiB reserved = 50176 bytes a block: 4 blocks in 228 KiB.
  const Occupancy o = theoretical_occupancy({64, 32, 48 * 1024});
  EXPECT_EQ(o.blocks_by_shared, 4u);
  EXPECT_EQ(o.limiter, "shared memory");
  EXPECT_DOUBLE_EQ(o.occupancy, 8.0 / 64);
  EXPECT_DOUBLE_EQ(o.occupancy_without_limiter, 1.0);  // then 32 blocks of 2 warps
}

TEST(Occupancy, TheBlockLimitBindsSmallBlocks) {
  const Occupancy o = theoretical_occupancy({32, 16, 0});
  EXPECT_EQ(o.limiter, "blocks");
  EXPECT_EQ(o.active_blocks, 32u);
  EXPECT_DOUBLE_EQ(o.occupancy, 0.5);
}

TEST(Occupancy, AnEmptyOrOversizedBlockHasNoOccupancy) {
  EXPECT_EQ(theoretical_occupancy({0, 32, 0}).limiter, "none");
  EXPECT_EQ(theoretical_occupancy({4096, 32, 0}).active_blocks, 0u);
}

TEST(Occupancy, JsonGivesNullForAResourceTheKernelDoesNotUse) {
  const nlohmann::json j = to_json(theoretical_occupancy({64, 0, 0}));
  EXPECT_TRUE(j["blocks_by"]["registers"].is_null());
  EXPECT_EQ(j["blocks_by"]["warps"], 32);
  EXPECT_EQ(j["limiter"], "warps");
}

}  // namespace
}  // namespace raylab
