// GPU tests skip, saying why, where no CUDA device is present (CI); the device machine runs them.
#pragma once

#include <string>

#include "profiling/gpu_devices.h"

namespace raylab::testing {

// Empty when a device is usable, else the reason there is none.
inline const std::string& gpu_missing_reason() {
  static const std::string reason = [] {
    const GpuInventory inventory = query_gpus();
    return inventory.devices.empty() ? "no CUDA device: " + inventory.reason_none : std::string();
  }();
  return reason;
}

}  // namespace raylab::testing

#define RAYLAB_SKIP_WITHOUT_GPU()                                                     \
  if (const std::string& why = ::raylab::testing::gpu_missing_reason(); !why.empty()) \
  GTEST_SKIP() << why
