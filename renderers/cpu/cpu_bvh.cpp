// cpu-omp over a binned-SAH BVH: the same tracer and the same image, with O(log n) primitive
// tests per ray instead of n, and the tracer compiled for the scene's feature set
// (cpu_renderer.h, CpuKernels::Specialised). The tree is the binary one collapsed to wide nodes
// (renderers/cpu/bvh4.h): 8-wide with one AVX2 test of eight boxes where the CPU has AVX2,
// else 4-wide with one SSE test of four. RAYLAB_CPU_BVH=bvh8|bvh4 forces one; bvh2 runs the
// binary tree itself (renderers/core/bvh.h), the one cuda-bvh traverses, for comparison.
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "renderers/cpu/cpu_renderer.h"
#include "renderers/registry.h"

namespace raylab {

namespace {

template <typename Accel>
using CpuBvh = CpuRenderer<Fp32, CpuThreading::OpenMP, Accel, CpuKernels::Specialised>;

template <typename Accel>
std::unique_ptr<Renderer> make_wide(uint32_t width) {
  auto r = std::make_unique<CpuBvh<Accel>>("cpu-bvh");
  r->accel().width = width;
  return r;
}

// Packets over the 8-wide tree unless RAYLAB_CPU_PACKETS=off (one ray at a time, as before
// them: for comparison).
std::unique_ptr<Renderer> make_wide(uint32_t width) {
  const char* v = std::getenv("RAYLAB_CPU_PACKETS");
  const std::string packets = v ? v : "";
  if (packets.empty() || packets == "on") return make_wide<Bvh4PacketAccel>(width);
  if (packets == "off") return make_wide<Bvh4Accel>(width);
  throw std::invalid_argument("RAYLAB_CPU_PACKETS=" + packets +
                              ": expected on (the default) or off");
}

}  // namespace

void register_cpu_bvh(Registry& registry) {
  // The tree-indexed random numbers need node numbers below 2^31 (as cpu_variants.cpp).
  constexpr uint32_t kMaxDepth = 30;
  registry.add({"cpu-bvh",
                "the shared tracer over a binned-SAH BVH collapsed to wide SIMD nodes (8-wide "
                "AVX2 or 4-wide SSE), OpenMP over pixels",
                Device::Cpu, "fp32", ~0u, kMaxDepth, []() -> std::unique_ptr<Renderer> {
                  const char* v = std::getenv("RAYLAB_CPU_BVH");
                  const std::string tree = v ? v : "";
                  if (tree.empty() || tree == "auto") return make_wide(0);
                  if (tree == "bvh8") return make_wide(8);
                  if (tree == "bvh4") return make_wide(4);
                  if (tree == "bvh2") return std::make_unique<CpuBvh<BvhAccel>>("cpu-bvh");
                  throw std::invalid_argument("RAYLAB_CPU_BVH=" + tree +
                                              ": expected auto (the default), bvh8, bvh4 or bvh2");
                }});
}

}  // namespace raylab
