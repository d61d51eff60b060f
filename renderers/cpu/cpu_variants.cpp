// The paper's CPU rows (section 2) and the double-precision reference.
#include "renderers/cpu/cpu_renderer.h"
#include "renderers/registry.h"

namespace raylab {

// The tree-indexed random numbers need node numbers below 2^31.
constexpr uint32_t kCpuMaxDepth = 30;

void register_cpu_variants(Registry& registry) {
  // Over the BVH: BvhAccel returns BruteForce's closest hit and occlusion exactly (bvh.h), so
  // the image is the brute-force one (tests/cpu/bvh_variants_test.cpp checks it), only faster.
  registry.add({"reference",
                "ground truth: the shared tracer in double precision over a BVH, OpenMP over "
                "pixels",
                Device::Cpu, "fp64", ~0u, kCpuMaxDepth, [] {
                  return std::make_unique<CpuRenderer<Fp64, CpuThreading::OpenMP, BvhAccel>>(
                      "reference");
                }});
  registry.add({"cpu-baseline", "the paper's CPU baseline: single thread, recursive, float",
                Device::Cpu, "fp32", ~0u, kCpuMaxDepth, [] {
                  return std::make_unique<CpuRenderer<Fp32, CpuThreading::Single>>("cpu-baseline");
                }});
  registry.add(
      {"cpu-omp", "the paper's CPU OMP: cpu-baseline with OpenMP over pixels (dynamic schedule)",
       Device::Cpu, "fp32", ~0u, kCpuMaxDepth,
       [] { return std::make_unique<CpuRenderer<Fp32, CpuThreading::OpenMP>>("cpu-omp"); }});
}

}  // namespace raylab
