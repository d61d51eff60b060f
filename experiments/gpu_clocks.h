// GPU clocks at the start and end of a run, so a result taken on a throttling GPU says so.
// Read with nvidia-smi (the runtime reports only the maximum clock, not the current one).
#pragma once

#include <nlohmann/json.hpp>
#include <optional>

namespace raylab {

struct GpuClocks {
  int sm_mhz = 0;
  int memory_mhz = 0;
};

// Device 0's current clocks; nullopt when nvidia-smi is missing or says nothing usable.
std::optional<GpuClocks> read_gpu_clocks();

nlohmann::json to_json(const std::optional<GpuClocks>& clocks);

// The header's "clocks" object: start, end (null when unknown) and throttled, which is true
// when the end SM clock is more than 10% below the start.
nlohmann::json clocks_json(const std::optional<GpuClocks>& start,
                           const std::optional<GpuClocks>& end);

}  // namespace raylab
