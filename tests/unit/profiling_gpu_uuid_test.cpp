// GPU UUIDs read as nvidia-smi prints them, so a record's gpu_uuid can be matched against
// `nvidia-smi -L` by eye or by script.
#include <gtest/gtest.h>

#include "profiling/gpu_devices.h"

namespace raylab {
namespace {

TEST(GpuUuid, FormattedLikeNvidiaSmi) {
  const unsigned char bytes[16] = {0x8a, 0x1b, 0x2c, 0x3d, 0x4e, 0x5f, 0x60, 0x71,
                                   0x82, 0x93, 0xa4, 0xb5, 0xc6, 0xd7, 0xe8, 0xf9};
  EXPECT_EQ(format_gpu_uuid(bytes), "GPU-8a1b2c3d-4e5f-6071-8293-a4b5c6d7e8f9");
  const unsigned char zeros[16] = {};
  EXPECT_EQ(format_gpu_uuid(zeros), "GPU-00000000-0000-0000-0000-000000000000");
}

}  // namespace
}  // namespace raylab
