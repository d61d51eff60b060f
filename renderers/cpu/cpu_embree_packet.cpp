// cpu-embree with Embree's 8-wide packet API (renderers/cpu/embree_accel.h, EmbreePacketAccel):
// the same tracer over the same Embree scene, its camera rays in tiles of 4 x 2 pixels
// (tile_tracer.h) traced by rtcIntersect8, its shadow rays by rtcOccluded8 in packets of
// neighbouring pixels' and of one hit point's rays. The anchor for cpu-bvh's packets: what a
// user would pick to trace coherent rays on a CPU. Built only where CMake found Embree.
#include "renderers/cpu/cpu_renderer.h"
#include "renderers/cpu/embree_accel.h"
#include "renderers/registry.h"

namespace raylab {

void register_cpu_embree_packet(Registry& registry) {
  // The tree-indexed random numbers need node numbers below 2^31 (as cpu_variants.cpp).
  constexpr uint32_t kMaxDepth = 30;
  registry.add(
      {"cpu-embree-packet",
       "cpu-embree with Embree's 8-wide packets: camera rays in tiles of 4 x 2 pixels "
       "(rtcIntersect8), shadow rays of neighbouring pixels and of one hit point "
       "(rtcOccluded8), the rest one at a time; OpenMP over tiles",
       Device::Cpu, "fp32", ~0u, kMaxDepth, [] {
         return std::make_unique<CpuRenderer<Fp32, CpuThreading::OpenMP, EmbreePacketAccel>>(
             "cpu-embree-packet");
       }});
}

}  // namespace raylab
