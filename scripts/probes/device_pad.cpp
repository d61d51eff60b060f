// LD_PRELOAD library for scripts/probe-l2-placement.sh: before main(), allocates
// RAYLAB_PROBE_PAD_MB MiB of device memory in the primary context and keeps it, so every later
// allocation of the process (scene, framebuffer, the recursion stack's local memory) lands at
// other physical addresses. Nothing else in the process changes: no kernel, no copy.
// Built by the probe: g++ -shared -fPIC device_pad.cpp -lcuda
#include <cuda.h>

#include <cstdio>
#include <cstdlib>

namespace {

__attribute__((constructor)) void reserve_device_pad() {
  const char* mb = std::getenv("RAYLAB_PROBE_PAD_MB");
  if (!mb || std::atoll(mb) <= 0) return;
  const size_t bytes = size_t(std::atoll(mb)) << 20;
  CUdevice device;
  CUcontext context;
  CUdeviceptr pad;
  if (cuInit(0) != CUDA_SUCCESS || cuDeviceGet(&device, 0) != CUDA_SUCCESS ||
      cuDevicePrimaryCtxRetain(&context, device) != CUDA_SUCCESS ||
      cuCtxSetCurrent(context) != CUDA_SUCCESS || cuMemAlloc(&pad, bytes) != CUDA_SUCCESS) {
    std::fprintf(stderr, "device_pad: could not reserve %s MiB\n", mb);
    std::exit(3);
  }
  std::fprintf(stderr, "device_pad: %s MiB reserved at 0x%llx\n", mb,
               static_cast<unsigned long long>(pad));
}

}  // namespace
