// cpu-omp over a binned-SAH BVH: the same tracer and the same image, with O(log n) primitive
// tests per ray instead of n, and the tracer compiled for the scene's feature set
// (cpu_renderer.h, CpuKernels::Specialised). The tree is the binary one collapsed to 4-wide
// nodes that one SSE test checks four boxes of (renderers/cpu/bvh4.h); RAYLAB_CPU_BVH=bvh2 runs
// the binary tree itself (renderers/core/bvh.h), the one cuda-bvh traverses, for comparison.
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "renderers/cpu/cpu_renderer.h"
#include "renderers/registry.h"

namespace raylab {

namespace {

template <typename Accel>
std::unique_ptr<Renderer> make_cpu_bvh() {
  return std::make_unique<CpuRenderer<Fp32, CpuThreading::OpenMP, Accel, CpuKernels::Specialised>>(
      "cpu-bvh");
}

}  // namespace

void register_cpu_bvh(Registry& registry) {
  // The tree-indexed random numbers need node numbers below 2^31 (as cpu_variants.cpp).
  constexpr uint32_t kMaxDepth = 30;
  registry.add({"cpu-bvh",
                "the shared tracer over a binned-SAH BVH collapsed to 4-wide SSE nodes, OpenMP "
                "over pixels",
                Device::Cpu, "fp32", ~0u, kMaxDepth, []() -> std::unique_ptr<Renderer> {
                  const char* v = std::getenv("RAYLAB_CPU_BVH");
                  const std::string tree = v ? v : "";
                  if (tree.empty() || tree == "bvh4") return make_cpu_bvh<Bvh4Accel>();
                  if (tree == "bvh2") return make_cpu_bvh<BvhAccel>();
                  throw std::invalid_argument("RAYLAB_CPU_BVH=" + tree +
                                              ": expected bvh4 (the default) or bvh2");
                }});
}

}  // namespace raylab
