// Primitive boxes as every BVH builder uses them, host (bvh_build.cpp) and device (the GPU
// LBVH, renderers/cuda/lbvh_build.cu): padded outwards so float rounding in the box test or the
// primitive test never puts a hit outside its box (bvh.h, kBvhMargin).
#pragma once

#include <cmath>
#include <cstdint>

#include "hd.h"
#include "scene_view.h"
#include "vec.h"

namespace raylab {

// Relative padding of every primitive box: 1e-5 of the largest coordinate magnitude plus 1e-5
// of the largest extent, over 100 float ulps of each.
constexpr float kBoxPadRelative = 1e-5f;
// The smallest normal float: keeps a primitive at the origin from a zero-thickness box.
constexpr float kBoxPadFloor = 1.17549435e-38f;

RAYLAB_HD RAYLAB_INLINE void pad_box(Vec3f* lo, Vec3f* hi) {
  const float magnitude =
      fmaxf(fmaxf(fmaxf(fabsf(lo->x), fabsf(lo->y)), fmaxf(fabsf(lo->z), fabsf(hi->x))),
            fmaxf(fabsf(hi->y), fabsf(hi->z)));
  const float extent = fmaxf(fmaxf(hi->x - lo->x, hi->y - lo->y), hi->z - lo->z);
  // A product and a sum, each rounded: nvcc would otherwise contract them into one fma, whose
  // single rounding differs from the host's two where the product is a tie (coordinates with
  // few significant bits, as scene files have), and the GPU LBVH would pad such a box one ulp
  // differently from the host's build.
#ifdef __CUDA_ARCH__
  const float p = __fadd_rn(__fmul_rn(kBoxPadRelative, magnitude + extent), kBoxPadFloor);
#else
  const float p = kBoxPadRelative * (magnitude + extent) + kBoxPadFloor;
#endif
  *lo = Vec3f(lo->x - p, lo->y - p, lo->z - p);
  *hi = Vec3f(hi->x + p, hi->y + p, hi->z + p);
}

// Primitive `prim` of the scene (spheres 0..S-1, triangles S..S+T-1), padded.
RAYLAB_HD RAYLAB_INLINE void padded_primitive_box(const SceneView& scene, uint32_t prim, Vec3f* lo,
                                                  Vec3f* hi) {
  if (prim < scene.sphere_count) {
    const Vec4f s = scene.spheres[prim];
    const float r = fabsf(s.w);
    *lo = Vec3f(s.x - r, s.y - r, s.z - r);
    *hi = Vec3f(s.x + r, s.y + r, s.z + r);
  } else {
    const Vec3u t = scene.triangles[prim - scene.sphere_count];
    const Vec3f a = scene.vertices[t.x], b = scene.vertices[t.y], c = scene.vertices[t.z];
    *lo = Vec3f(fminf(fminf(a.x, b.x), c.x), fminf(fminf(a.y, b.y), c.y),
                fminf(fminf(a.z, b.z), c.z));
    *hi = Vec3f(fmaxf(fmaxf(a.x, b.x), c.x), fmaxf(fmaxf(a.y, b.y), c.y),
                fmaxf(fmaxf(a.z, b.z), c.z));
  }
  pad_box(lo, hi);
}

}  // namespace raylab
