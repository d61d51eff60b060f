// Rays and hits. A ray leaving a surface starts outside its hit point's rounding error box, on
// the side it leaves (float_error.h, Tracer::shade_node), and the intersection tests count a hit
// only beyond its own error bound (intersect.h): no scale-dependent epsilon anywhere
// (docs/model.md, "Spawning rays"). It also remembers the primitive it leaves from, whose rules
// still save work and doubt:
//   - leaving a triangle, or leaving a sphere outwards: that primitive is skipped (a plane or a
//     convex surface cannot be hit again by a ray leaving it);
//   - leaving a sphere inwards (refraction, internal reflection): only its far root counts.
#pragma once

#include <cstdint>

#include "hd.h"
#include "vec.h"

namespace raylab {

constexpr uint32_t kNoPrimitive = 0xffffffffu;

template <typename T>
struct Ray {
  Vec3<T> origin;
  Vec3<T> dir;                          // unit length
  uint32_t origin_prim = kNoPrimitive;  // spheres 0..S-1, then triangles S..S+T-1
  bool origin_inside = false;           // the ray starts on origin_prim going into it
};

template <typename T>
struct Hit {
  T t;
  uint32_t prim = kNoPrimitive;
  RAYLAB_HD bool found() const { return prim != kNoPrimitive; }
};

}  // namespace raylab
