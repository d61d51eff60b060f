// --devices and the CUDA_VISIBLE_DEVICES each worker gets.
#include <gtest/gtest.h>

#include <stdexcept>

#include "experiments/worker_devices.h"

namespace raylab {
namespace {

std::string error_of(const std::string& text, int available, bool check = true) {
  try {
    parse_devices(text, available, check, "no driver");
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(WorkerDevices, AllAndLists) {
  EXPECT_EQ(parse_devices("all", 4, true), (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(parse_devices("0", 4, true), (std::vector<int>{0}));
  EXPECT_EQ(parse_devices("3,1", 4, true), (std::vector<int>{3, 1}));
  EXPECT_EQ(parse_devices(" 0 , 2 ", 4, true), (std::vector<int>{0, 2}));
}

TEST(WorkerDevices, ErrorsSayWhy) {
  EXPECT_NE(error_of("all", 0).find("no GPU to run on"), std::string::npos);
  EXPECT_NE(error_of("all", 0).find("no driver"), std::string::npos);
  EXPECT_NE(error_of("all", 0, false).find("no GPU"), std::string::npos);  // stand-in or not
  EXPECT_NE(error_of("2", 2).find("there is no device 2 (this process sees 2: 0..1)"),
            std::string::npos)
      << error_of("2", 2);
  EXPECT_NE(error_of("0", 0).find("sees no CUDA device"), std::string::npos);
  EXPECT_NE(error_of("0,0", 2).find("appears twice"), std::string::npos);
  for (const char* bad : {"", "x", "0,", ",1", "-1", "1.5", "0;1", "gpu0"})
    EXPECT_NE(error_of(bad, 4).find("expected 'all' or device indices"), std::string::npos) << bad;
}

TEST(WorkerDevices, StandInAcceptsIndicesWithoutDevices) {
  EXPECT_EQ(parse_devices("0,1", 0, false), (std::vector<int>{0, 1}));
}

TEST(WorkerDevices, CudaVisibleDevicesFollowsTheParentsList) {
  EXPECT_EQ(cuda_visible_devices_for(1, nullptr), "1");
  EXPECT_EQ(cuda_visible_devices_for(1, "2,3"), "3");
  EXPECT_EQ(cuda_visible_devices_for(0, "GPU-aaaa, GPU-bbbb"), "GPU-aaaa");
  EXPECT_EQ(cuda_visible_devices_for(1, "GPU-aaaa, GPU-bbbb"), "GPU-bbbb");
  // Past the parent's list (or an empty one) the worker sees no device, never another one.
  EXPECT_EQ(cuda_visible_devices_for(2, "2,3"), "-1");
  EXPECT_EQ(cuda_visible_devices_for(0, ""), "-1");
}

}  // namespace
}  // namespace raylab
