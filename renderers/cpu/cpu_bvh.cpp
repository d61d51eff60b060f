// cpu-omp over a binned-SAH BVH (renderers/core/bvh.h): the same tracer and the same image,
// with O(log n) primitive tests per ray instead of n, and the tracer compiled for the scene's
// feature set (cpu_renderer.h, CpuKernels::Specialised).
#include "renderers/cpu/cpu_renderer.h"
#include "renderers/registry.h"

namespace raylab {

void register_cpu_bvh(Registry& registry) {
  // The tree-indexed random numbers need node numbers below 2^31 (as cpu_variants.cpp).
  constexpr uint32_t kMaxDepth = 30;
  registry.add({"cpu-bvh", "the shared tracer over a binned-SAH BVH, OpenMP over pixels",
                Device::Cpu, "fp32", ~0u, kMaxDepth, [] {
                  return std::make_unique<
                      CpuRenderer<Fp32, CpuThreading::OpenMP, BvhAccel, CpuKernels::Specialised>>(
                      "cpu-bvh");
                }});
}

}  // namespace raylab
