#include "experiments/gpu_clocks.h"

#include <cstdio>
#include <string>

namespace raylab {

std::optional<GpuClocks> read_gpu_clocks() {
  FILE* pipe = ::popen(
      "command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -i 0 "
      "--query-gpu=clocks.sm,clocks.mem --format=csv,noheader,nounits 2>/dev/null",
      "r");
  if (!pipe) return std::nullopt;
  char line[256] = {0};
  bool got = std::fgets(line, sizeof(line), pipe) != nullptr;
  ::pclose(pipe);
  if (!got) return std::nullopt;
  GpuClocks c;
  if (std::sscanf(line, " %d , %d", &c.sm_mhz, &c.memory_mhz) != 2) return std::nullopt;
  if (c.sm_mhz <= 0) return std::nullopt;
  return c;
}

nlohmann::json to_json(const std::optional<GpuClocks>& clocks) {
  if (!clocks) return nullptr;
  return {{"sm_mhz", clocks->sm_mhz}, {"memory_mhz", clocks->memory_mhz}};
}

nlohmann::json clocks_json(const std::optional<GpuClocks>& start,
                           const std::optional<GpuClocks>& end) {
  nlohmann::json j = {{"start", to_json(start)}, {"end", to_json(end)}, {"throttled", nullptr}};
  if (start && end) j["throttled"] = end->sm_mhz < 0.9 * start->sm_mhz;
  return j;
}

}  // namespace raylab
