#include <cuda_runtime.h>

#include <algorithm>
#include <cstdint>
#include <string>

#include "profiling/l2_flush.h"

namespace raylab {
namespace {

// Ordinary cached loads, so every line of the buffer is allocated in L2. The XOR feeds a store
// that never happens (the buffer is zero), which keeps the compiler from dropping the loads.
__global__ void read_every_line(const uint4* __restrict__ data, size_t count, unsigned* sink) {
  unsigned acc = 0;
  for (size_t i = blockIdx.x * size_t(blockDim.x) + threadIdx.x; i < count;
       i += size_t(gridDim.x) * blockDim.x) {
    const uint4 v = data[i];
    acc ^= v.x ^ v.y ^ v.z ^ v.w;
  }
  if (acc != 0) *sink = acc;
}

std::string cuda_failure(const char* what, cudaError_t e) {
  return std::string("L2 flush: ") + what + " failed: " + cudaGetErrorName(e) + " (" +
         cudaGetErrorString(e) + ")";
}

// Hopper's L2 is two partitions that may each hold a copy of a line, and its replacement is not
// strict LRU: four times the reported size leaves none of the profiled work's lines behind.
constexpr size_t kL2Multiple = 4;
constexpr size_t kMinimumBytes = size_t(64) << 20;

}  // namespace

std::string L2Flusher::prepare() {
  int device = 0, l2_bytes = 0;
  if (cudaError_t e = cudaGetDevice(&device); e != cudaSuccess)
    return cuda_failure("cudaGetDevice", e);
  if (cudaError_t e = cudaDeviceGetAttribute(&l2_bytes, cudaDevAttrL2CacheSize, device);
      e != cudaSuccess)
    return cuda_failure("cudaDeviceGetAttribute(L2 size)", e);
  const size_t bytes = std::max(kMinimumBytes, kL2Multiple * static_cast<size_t>(l2_bytes));
  if (std::string e = buffer_.allocate(bytes); !e.empty())
    return "L2 flush: the eviction buffer: " + e;
  if (std::string e = sink_.allocate(sizeof(unsigned)); !e.empty()) return "L2 flush: " + e;
  return flush();  // the memset left dirty lines; reading once more leaves clean ones
}

std::string L2Flusher::flush() {
  if (!buffer_.get() || !sink_.get()) return "L2 flush: prepare() was not called or failed";
  int device = 0, sms = 0;
  cudaGetDevice(&device);
  cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, device);
  const size_t count = buffer_.bytes() / sizeof(uint4);
  read_every_line<<<std::max(1, sms) * 4, 512>>>(static_cast<const uint4*>(buffer_.get()), count,
                                                 static_cast<unsigned*>(sink_.get()));
  if (cudaError_t e = cudaGetLastError(); e != cudaSuccess)
    return cuda_failure("launching the eviction kernel", e);
  if (cudaError_t e = cudaDeviceSynchronize(); e != cudaSuccess)
    return cuda_failure("the eviction kernel", e);
  return "";
}

}  // namespace raylab
