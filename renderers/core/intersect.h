// Ray/primitive intersection, host and device, any precision.
#pragma once

#include "precision.h"
#include "ray.h"
#include "scene_view.h"

namespace raylab {

// Ray/sphere with the discriminant computed as r^2 - |f - (f.d)d|^2 instead of b^2 - c: the
// textbook form loses every digit when the sphere is large or far (the paper's ground sphere of
// radius 10000 at y = -10004), this one keeps them (Haines et al., Ray Tracing Gems ch. 7).
// Unlike the paper's code it does not give up when the closest approach is behind the origin,
// so a ray that starts inside a sphere finds its exit.
template <typename P>
RAYLAB_HD RAYLAB_INLINE bool intersect_sphere(const Vec4f& sphere, const Ray<typename P::Real>& ray,
                                              bool far_only, typename P::Real t_max,
                                              typename P::Real* t_out) {
  using T = typename P::Real;
  using Lit = typename P::Lit;
  const Vec3<T> centre{T(sphere.x), T(sphere.y), T(sphere.z)};
  const T radius = T(sphere.w);
  const Vec3<T> f = ray.origin - centre;
  const T b = dot(f, ray.dir);
  const Vec3<T> l = f - ray.dir * b;
  const T disc = radius * radius - dot(l, l);
  if (disc < T(0)) return false;
  const T root = math_sqrt(disc);
  const T q = b > T(0) ? -(b + root) : (root - b);
  if (q == T(0)) return false;
  const T c = dot(f, f) - radius * radius;
  // The paper's code divides with a double literal in the way; Lit keeps that leak in the
  // baseline and is float elsewhere.
  T t0 = T(c * (Lit(1.0) / q)), t1 = q;
  if (t0 > t1) {
    T tmp = t0;
    t0 = t1;
    t1 = tmp;
  }
  const T t = (far_only || t0 <= T(0)) ? t1 : t0;
  if (!(t > T(0) && t < t_max)) return false;
  *t_out = t;
  return true;
}

// Watertight ray/triangle (Woop, Benthin and Wald, JCGT 2013): edge functions in a ray-aligned
// frame, so a ray through a shared edge hits one of the two triangles, never neither.
template <typename P>
RAYLAB_HD RAYLAB_INLINE bool intersect_triangle(const Vec3f& a, const Vec3f& b, const Vec3f& c,
                                                const Ray<typename P::Real>& ray,
                                                typename P::Real t_max, typename P::Real* t_out) {
  using T = typename P::Real;
  // Permute so that z is the ray direction's largest axis.
  const T ax = math_abs(ray.dir.x), ay = math_abs(ray.dir.y), az = math_abs(ray.dir.z);
  int kz = ax > ay ? (ax > az ? 0 : 2) : (ay > az ? 1 : 2);
  int kx = kz == 2 ? 0 : kz + 1;
  int ky = kx == 2 ? 0 : kx + 1;
  if (ray.dir[kz] < T(0)) {
    int tmp = kx;
    kx = ky;
    ky = tmp;
  }
  const T sz = T(1) / ray.dir[kz];
  const T sx = ray.dir[kx] * sz, sy = ray.dir[ky] * sz;
  const Vec3<T> pa = Vec3<T>(a) - ray.origin, pb = Vec3<T>(b) - ray.origin,
                pc = Vec3<T>(c) - ray.origin;
  const T Ax = pa[kx] - sx * pa[kz], Ay = pa[ky] - sy * pa[kz];
  const T Bx = pb[kx] - sx * pb[kz], By = pb[ky] - sy * pb[kz];
  const T Cx = pc[kx] - sx * pc[kz], Cy = pc[ky] - sy * pc[kz];
  // The same edge of two triangles gives the same products in the opposite order, so its edge
  // function is exactly negated: a ray through it is inside one triangle or on the edge of both.
  // (Woop et al. redo exact zeros in double; we accept zero as inside, which keeps the fp32
  // variants free of double instructions.)
  const T U = Cx * By - Cy * Bx, V = Ax * Cy - Ay * Cx, W = Bx * Ay - By * Ax;
  if ((U < T(0) || V < T(0) || W < T(0)) && (U > T(0) || V > T(0) || W > T(0))) return false;
  const T det = U + V + W;
  if (det == T(0)) return false;
  const T Az = sz * pa[kz], Bz = sz * pb[kz], Cz = sz * pc[kz];
  const T t_scaled = U * Az + V * Bz + W * Cz;
  const T t = t_scaled / det;
  if (!(t > T(0) && t < t_max)) return false;
  *t_out = t;
  return true;
}

// Brute force over every primitive: the paper's acceleration structure (none). Accelerated
// variants supply their own with the same two functions.
struct BruteForce {
  template <typename P>
  RAYLAB_HD static Hit<typename P::Real> closest(const SceneView& scene,
                                                 const Ray<typename P::Real>& ray,
                                                 typename P::Real t_max) {
    using T = typename P::Real;
    Hit<T> hit{t_max, kNoPrimitive};
    for (uint32_t i = 0; i < scene.sphere_count; ++i) {
      const bool self = i == ray.origin_prim;
      if (self && !ray.origin_inside) continue;
      T t;
      if (intersect_sphere<P>(scene.spheres[i], ray, self, hit.t, &t)) hit = {t, i};
    }
    for (uint32_t i = 0; i < scene.triangle_count; ++i) {
      const uint32_t prim = scene.sphere_count + i;
      if (prim == ray.origin_prim) continue;
      const Vec3u tri = scene.triangles[i];
      T t;
      if (intersect_triangle<P>(scene.vertices[tri.x], scene.vertices[tri.y], scene.vertices[tri.z],
                                ray, hit.t, &t))
        hit = {t, prim};
    }
    return hit;
  }

  // Any hit before t_max: shadow rays stop at the first occluder.
  template <typename P>
  RAYLAB_HD static bool occluded(const SceneView& scene, const Ray<typename P::Real>& ray,
                                 typename P::Real t_max) {
    using T = typename P::Real;
    for (uint32_t i = 0; i < scene.sphere_count; ++i) {
      const bool self = i == ray.origin_prim;
      if (self && !ray.origin_inside) continue;
      T t;
      if (intersect_sphere<P>(scene.spheres[i], ray, self, t_max, &t)) return true;
    }
    for (uint32_t i = 0; i < scene.triangle_count; ++i) {
      const uint32_t prim = scene.sphere_count + i;
      if (prim == ray.origin_prim) continue;
      const Vec3u tri = scene.triangles[i];
      T t;
      if (intersect_triangle<P>(scene.vertices[tri.x], scene.vertices[tri.y], scene.vertices[tri.z],
                                ray, t_max, &t))
        return true;
    }
    return false;
  }
};

}  // namespace raylab
