// Camera rays. Pixel row 0 is the top of the image; tan(fov/2) scales y, times the aspect ratio
// for x (the paper's convention). One sample per pixel goes through the pixel centre; more are
// jittered uniformly over the pixel, centred (the paper's jitter was in (0,1] added before the
// +0.5, shifting every sample by half a pixel).
#pragma once

#include "precision.h"
#include "ray.h"
#include "rng.h"
#include "scene_types.h"

namespace raylab {

template <typename P>
RAYLAB_HD RAYLAB_INLINE Ray<typename P::Real> camera_ray(const Camera& cam, uint32_t width,
                                                         uint32_t height, uint32_t x, uint32_t y,
                                                         uint32_t spp, const RngKey& key) {
  using T = typename P::Real;
  T jx = T(0.5), jy = T(0.5);
  if (spp > 1) {
    Random4 r = draw(key, 1, Purpose::PixelJitter);
    jx = T(to_unit_float(r.v[0]));
    jy = T(to_unit_float(r.v[1]));
  }
  const T tan_half = T(cam.tan_half_fov);
  const T aspect = T(width) / T(height);
  const T px = (T(2) * ((T(x) + jx) / T(width)) - T(1)) * tan_half * aspect;
  const T py = (T(1) - T(2) * ((T(y) + jy) / T(height))) * tan_half;
  Ray<T> ray;
  ray.origin = Vec3<T>(cam.position);
  ray.dir = normalize(Vec3<T>(cam.right) * px + Vec3<T>(cam.up) * py + Vec3<T>(cam.forward));
  return ray;
}

}  // namespace raylab
