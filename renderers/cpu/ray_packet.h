// A packet of up to eight float rays for the AVX2 packet traversals of the 8-wide tree
// (renderers/cpu/bvh8_packet.h): each field a row of eight lanes (structure of arrays), so one
// AVX2 load reads that field of every ray. A query takes a lane mask (bit i: lane i is live).
// The caller sets the live lanes' rays (set()); the traversal completes the packet first
// (complete_packet, bvh8_packet.h): the inverse directions of every lane at once, and the
// lanes outside the mask made copies of a live one, so their arithmetic is finite and their
// answers, discarded, cost nothing odd.
#pragma once

#include <cstdint>

#include "renderers/core/ray.h"

namespace raylab {

constexpr uint32_t kPacketWidth = 8;
constexpr uint32_t kAllPacketLanes = (1u << kPacketWidth) - 1;

struct alignas(32) RayPacket8 {
  float origin[3][kPacketWidth];
  float dir[3][kPacketWidth];
  float inv_dir[3][kPacketWidth];  // BvhRay<float>'s safe inverse, as the single-ray box test
  float t_max[kPacketWidth];
  uint32_t origin_prim[kPacketWidth];
  uint32_t origin_inside[kPacketWidth];  // 1 where the ray starts into origin_prim, else 0

  void set(uint32_t lane, const Ray<float>& r, float limit) {
    origin[0][lane] = r.origin.x;
    origin[1][lane] = r.origin.y;
    origin[2][lane] = r.origin.z;
    dir[0][lane] = r.dir.x;
    dir[1][lane] = r.dir.y;
    dir[2][lane] = r.dir.z;
    t_max[lane] = limit;
    origin_prim[lane] = r.origin_prim;
    origin_inside[lane] = r.origin_inside ? 1u : 0u;
  }

  // Lane `lane` as the scalar tests take it.
  Ray<float> ray(uint32_t lane) const {
    Ray<float> r;
    r.origin = {origin[0][lane], origin[1][lane], origin[2][lane]};
    r.dir = {dir[0][lane], dir[1][lane], dir[2][lane]};
    r.origin_prim = origin_prim[lane];
    r.origin_inside = origin_inside[lane] != 0;
    return r;
  }
};

}  // namespace raylab
