// Kernel and memory-copy records from the CUPTI Activity API, each attributed to the innermost
// raylab::NvtxRange it ran in (through CUPTI external correlation ids pushed by NvtxRange while
// a trace is active). Tracing needs no profiling permission and barely perturbs timings.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace raylab {

struct KernelRecord {
  std::string name;
  std::string range;  // innermost NVTX/raylab range; empty when launched outside any
  double start_ns = 0, end_ns = 0;
  // How the driver set the launch up: its shared-memory carve-out of the unified L1/shared
  // cache (what is left is L1), and the registers each thread got. Both bear on cache counts.
  uint32_t shared_memory_config_bytes = 0;
  uint32_t registers_per_thread = 0;
};

struct MemcpyRecord {
  std::string kind;  // "HtoD", "DtoH", "DtoD", ...
  uint64_t bytes = 0;
  double start_ns = 0, end_ns = 0;
  std::string range;
};

// "render_fixed" from "_ZN6raylab12render_fixedENS_9SceneViewENS_8PixelJobE": demangled, without
// namespace, return type and parameters, so profiles read like the paper's tables.
std::string short_kernel_name(const std::string& symbol);

// One trace at a time per process (CUPTI allows one subscriber); a second one is unavailable.
class ActivityTrace {
 public:
  // Enables CUPTI activity (concurrent kernel, memcpy, external correlation) if available.
  ActivityTrace();
  ~ActivityTrace();
  ActivityTrace(const ActivityTrace&) = delete;
  ActivityTrace& operator=(const ActivityTrace&) = delete;

  bool available() const;
  std::string reason() const;  // why not available
  // Flush and take the records gathered so far.
  std::vector<KernelRecord> kernels();
  std::vector<MemcpyRecord> memcpys();

 private:
  bool available_ = false;
  std::string reason_;
};

}  // namespace raylab
