// The CUDA devices this process sees, or why it sees none. Built without CUDA, the answer is
// always "none" with that reason, so callers need no #ifdef.
#pragma once

#include <string>
#include <vector>

namespace raylab {

struct GpuDevice {
  int index = 0;
  std::string name;
  int cc_major = 0, cc_minor = 0;
  size_t memory_bytes = 0;
  int sm_count = 0;
  int sm_clock_khz = 0;  // current max clock as the runtime reports it
  int memory_clock_khz = 0;
  int memory_bus_bits = 0;
  std::string uuid;  // "GPU-xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx" as nvidia-smi prints it
};

struct GpuInventory {
  std::vector<GpuDevice> devices;
  std::string reason_none;  // set when devices is empty
  int driver_version = 0;   // e.g. 13000; 0 when no driver
  int runtime_version = 0;
};

GpuInventory query_gpus();

// "13.0" from 13000.
std::string cuda_version_string(int version);

// The 16 bytes of cudaDeviceProp::uuid as nvidia-smi prints them ("GPU-" and 8-4-4-4-12 hex).
std::string format_gpu_uuid(const unsigned char bytes[16]);

}  // namespace raylab
