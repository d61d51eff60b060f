// --devices: which CUDA devices get a worker process, and what each worker's
// CUDA_VISIBLE_DEVICES must say so that it sees exactly that device as its device 0.
#pragma once

#include <string>
#include <vector>

namespace raylab {

// "all" or a comma-separated list of device indices as this process sees them ("0,2,3").
// `available` is how many CUDA devices this process sees. "all" with none available is an
// error (no silent fall-back to the host: a user who asked for GPUs should hear there are
// none). With `check_available` false (the CPU stand-in for tests, see coordinator.h) explicit
// indices are accepted without a device behind them. Throws std::invalid_argument saying why.
std::vector<int> parse_devices(const std::string& text, int available, bool check_available,
                               const std::string& why_none = "");

// The worker's CUDA_VISIBLE_DEVICES for device `index` of this process. When this process was
// itself limited (`parent_visible` is its CUDA_VISIBLE_DEVICES, e.g. "2,3" or GPU UUIDs), its
// device 1 is the parent list's second entry ("3"), not physical device 1. Without a limit
// (null or unset) it is the index itself.
std::string cuda_visible_devices_for(int index, const char* parent_visible);

}  // namespace raylab
