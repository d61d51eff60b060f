#include <cuda_runtime.h>

#include "profiling/gpu_devices.h"

namespace raylab {

GpuInventory query_gpus() {
  GpuInventory inv;
  cudaDriverGetVersion(&inv.driver_version);
  cudaRuntimeGetVersion(&inv.runtime_version);
  int count = 0;
  cudaError_t err = cudaGetDeviceCount(&count);
  if (err != cudaSuccess) {
    inv.reason_none = std::string(cudaGetErrorName(err)) + ": " + cudaGetErrorString(err);
    if (err == cudaErrorInsufficientDriver && inv.driver_version == 0)
      inv.reason_none = "no NVIDIA driver is loaded (libcuda.so.1 not found): no GPU here";
    cudaGetLastError();
    return inv;
  }
  if (count == 0) inv.reason_none = "the driver reports no CUDA device";
  for (int i = 0; i < count; ++i) {
    cudaDeviceProp p{};
    if (cudaGetDeviceProperties(&p, i) != cudaSuccess) continue;
    GpuDevice d;
    d.index = i;
    d.name = p.name;
    d.cc_major = p.major;
    d.cc_minor = p.minor;
    d.memory_bytes = p.totalGlobalMem;
    d.sm_count = p.multiProcessorCount;
    cudaDeviceGetAttribute(&d.sm_clock_khz, cudaDevAttrClockRate, i);
    cudaDeviceGetAttribute(&d.memory_clock_khz, cudaDevAttrMemoryClockRate, i);
    cudaDeviceGetAttribute(&d.memory_bus_bits, cudaDevAttrGlobalMemoryBusWidth, i);
    d.uuid = format_gpu_uuid(reinterpret_cast<const unsigned char*>(p.uuid.bytes));
    inv.devices.push_back(d);
  }
  return inv;
}

}  // namespace raylab
