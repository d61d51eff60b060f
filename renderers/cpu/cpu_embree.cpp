// cpu-omp over Embree (renderers/cpu/embree_accel.h): the same tracer and random numbers, with
// Embree's BVH and traversal as the intersection structure. The reference for what a user would
// pick on a CPU. Built only where CMake found Embree.
#include "renderers/cpu/cpu_renderer.h"
#include "renderers/cpu/embree_accel.h"
#include "renderers/registry.h"

namespace raylab {

void register_cpu_embree(Registry& registry) {
  // The tree-indexed random numbers need node numbers below 2^31 (as cpu_variants.cpp).
  constexpr uint32_t kMaxDepth = 30;
  registry.add({"cpu-embree",
                "the shared tracer over Embree (high-quality BVH, robust mode, one ray at a time), "
                "OpenMP over pixels",
                Device::Cpu, "fp32", ~0u, kMaxDepth, [] {
                  return std::make_unique<CpuRenderer<Fp32, CpuThreading::OpenMP, EmbreeAccel>>(
                      "cpu-embree");
                }});
}

}  // namespace raylab
