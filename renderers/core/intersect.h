// Ray/primitive intersection, host and device, any precision, and the points rays hit, with
// their rounding error bounds (float_error.h): where a ray leaving them may start.
#pragma once

#include "float_error.h"
#include "precision.h"
#include "ray.h"
#include "scene_view.h"

namespace raylab {

// Which query a primitive test serves. A shadow ray must also be blocked robustly before its end
// (the light): a surface a rounding error from the light, such as a wall a light lies on, does
// not block it. A closest-hit query keeps the plain t < t_max, which makes the nearest hit the
// same whatever order a BVH visits primitives in.
enum class Query { Closest, Shadow };

// Ray/sphere with the discriminant computed as r^2 - |f - (f.d)d|^2 instead of b^2 - c: the
// textbook form loses every digit when the sphere is large or far (the paper's ground sphere of
// radius 10000 at y = -10004), this one keeps them (Haines et al., Ray Tracing Gems ch. 7).
// Unlike the paper's code it does not give up when the closest approach is behind the origin,
// so a ray that starts inside a sphere finds its exit.
//
// A root counts only where it is larger than its rounding error bound (docs/model.md, "Spawning
// rays"), as pbrt-v4 requires t's lower bound to be positive: a near root within rounding of
// zero means the origin lies on the sphere's surface, and the far root is taken instead (a ray
// leaving a floor under a ball resting on it enters the ball: the far root still shadows it; a
// ray leaving a sphere's coincident twin outwards has no far root ahead: no hit). Shadow rays
// also need the root below t_max by more than its bound. The bound is computed only for a root
// that passed the plain test, so a miss costs what it cost before.
template <typename P, Query Q = Query::Closest, bool kQuickAccept = true>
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
  const T rr = radius * radius;
  const T disc = rr - dot(l, l);
  if (disc < T(0)) return false;
  const T root = math_sqrt(disc);
  const T q = b > T(0) ? -(b + root) : (root - b);
  if (q == T(0)) return false;
  const T ff = dot(f, f);
  const T c = ff - rr;
  // The paper's code divides with a double literal in the way; Lit keeps that leak in the
  // baseline and is float elsewhere.
  T t0 = T(c * (Lit(1.0) / q)), t1 = q;
  // q is the root of the larger magnitude: after the swap it is t0, and negative (the origin is
  // inside, and the far root is c / q).
  const bool swapped = t0 > t1;
  if (swapped) {
    T tmp = t0;
    t0 = t1;
    t1 = tmp;
  }
  const bool near = !far_only && t0 > T(0);
  const T t = near ? t0 : t1;
  if (!(t > T(0) && t < t_max)) return false;

  // Error bounds of the roots, from the rounding of each step (u = unit roundoff, |d| = 1):
  //   f = o - c: u|f_i| each; b = f.d: E_b = gamma4 |f|_1;
  //   disc = r^2 - l.l with l = f - d b: l is orthogonal to d, so b's error moves l.l only to
  //     second order: E_disc = gamma6 2r (|f|_1 + r) + (gamma12 |f|_1)^2 (|l| <= r on a hit);
  //   root: E_root = E_disc / root + u root (or sqrt(E_disc) + u root when disc < 2 E_disc);
  //   q = -(b + root) or root - b, |q| = |b| + root: E_q = E_b + E_root + gamma3 |q|;
  //   c = f.f - r^2: E_c = gamma6 (f.f + r^2); t = c / q: E = (E_c + |t| E_q) / (|q| - E_q) +
  //     gamma5 |t|, or no useful bound (huge) where |q| <= E_q.
  const T f1 = math_abs(f.x) + math_abs(f.y) + math_abs(f.z);
  const T aq = math_abs(q);
  const T e_c = gamma_bound<T>(6) * (ff + rr);
  // Most roots lie far above their bound, and a test of a few products settles those (shadow
  // rays meeting the paper's spheres take this way, all but 67 of 392 thousand in its frame).
  // With K = 64 and S = |f|_1 + r, E_disc <= (2 gamma6 + gamma12^2) S^2, E_root <= sqrt(E_disc)
  // + u root in either form and root <= r, so |q| >= S / 16 > K (gamma4 + u + 8.46e-4) S /
  // (1 - K gamma3) makes |q| >= K E_q; with |c| >= K E_c that gives E <= |t| (2 / (K - 1) +
  // gamma5) < |t| / 31 for t = c / q: the root passes, and a shadow root 1 + 1/16 times below
  // t_max passes that test too. Whatever this accepts the full bound below accepts, with the
  // same root (kQuickAccept = false is the full bound alone, for the test that checks that).
  // |c| >= 64 E_c is written with 64 g(6) as one constant: the same decision (64 is a power of
  // two), and the host then computes e_c only for the full bound below (callgrind: 2 M fewer
  // instructions a paper frame, reports/baselines/spawn-cost-cpu-xeon-2core.md). e_c stays
  // above: declared below, sm_90's cuda-bvh leaf loops gained an instruction.
  if (kQuickAccept && (near || swapped) && aq * T(16) >= f1 + math_abs(radius) &&
      math_abs(c) >= (T(64) * gamma_bound<T>(6)) * (ff + rr) &&
      (Q != Query::Shadow || t * T(1.0625) < t_max)) {
    *t_out = t;
    return true;
  }
  const T e_b = gamma_bound<T>(4) * f1;
  const T e_disc = gamma_bound<T>(6) * T(2) * math_abs(radius) * (f1 + math_abs(radius)) +
                   (gamma_bound<T>(12) * f1) * (gamma_bound<T>(12) * f1);
  const T e_root = disc >= T(2) * e_disc ? e_disc / root + Rounding<T>::u * root
                                         : math_sqrt(e_disc) + Rounding<T>::u * root;
  const T e_q = e_b + e_root + gamma_bound<T>(3) * aq;
  // The chosen root is c / q when it is the near one, or the far one after a swap.
  T chosen = t, e = e_q;
  if (near || swapped)
    e = aq > e_q ? (e_c + math_abs(t) * e_q) / (aq - e_q) + gamma_bound<T>(5) * math_abs(t)
                 : T(3.0e38f);
  if (!(chosen > e)) {
    if (!near) return false;
    chosen = t1;  // the near root is within rounding of the origin: the origin is on the sphere
    e = e_q;      // not swapped: the far root is q
    if (!(chosen > e && chosen < t_max)) return false;
  }
  if (Q == Query::Shadow && !(chosen + e < t_max)) return false;
  *t_out = chosen;
  return true;
}

// A triangle in the frame of a ray (Woop, Benthin and Wald, JCGT 2013): translated to the
// ray's origin, permuted so that z is the direction's largest axis and sheared so that the
// direction is +z. The edge functions U, V, W are the barycentric coordinates of the ray's
// meeting with the plane (of a, b and c) times det = U + V + W, and t = t_scaled / det.
template <typename T>
struct RayTriangle {
  T U, V, W, det, t_scaled;
  T max_x, max_y, max_z;  // the largest |x|, |y|, |z| of the three vertices in that frame
};

// The edge function of the edge from p to q in the ray's frame, p.x q.y - p.y q.x, with each
// product rounded on its own (mul_rn): the edge from q to p gives the same two products in the
// opposite order, and x - y = -(y - x) exactly, so its value is exactly the negation. Contracted
// into an fma, one product is kept exact and the other rounded, and the order decides which: on
// a ray exactly through the edge (the two products equal) both triangles' values are then the
// same product's rounding error, of one sign, and the ray misses both where it is negative (the
// light-on-surface floor's diagonals under nvcc's default contraction: tests/unit/core_test.cpp).
template <typename T>
RAYLAB_HD RAYLAB_INLINE T edge_function(T px, T py, T qx, T qy) {
  return mul_rn(px, qy) - mul_rn(py, qx);
}

template <typename T>
RAYLAB_HD RAYLAB_INLINE RayTriangle<T> ray_triangle(const Vec3f& a, const Vec3f& b, const Vec3f& c,
                                                    const Ray<T>& ray) {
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
  RayTriangle<T> r;
  const T Ax = pa[kx] - sx * pa[kz], Ay = pa[ky] - sy * pa[kz];
  const T Bx = pb[kx] - sx * pb[kz], By = pb[ky] - sy * pb[kz];
  const T Cx = pc[kx] - sx * pc[kz], Cy = pc[ky] - sy * pc[kz];
  // The same edge of two triangles gives the same products in the opposite order, so its edge
  // function is exactly negated (edge_function): a ray through it is inside one triangle or on
  // the edge of both.
  r.U = edge_function(Cx, Cy, Bx, By);
  r.V = edge_function(Ax, Ay, Cx, Cy);
  r.W = edge_function(Bx, By, Ax, Ay);
  r.det = r.U + r.V + r.W;
  const T Az = sz * pa[kz], Bz = sz * pb[kz], Cz = sz * pc[kz];
  r.t_scaled = r.U * Az + r.V * Bz + r.W * Cz;
  const T mx = math_abs(Ax) > math_abs(Bx) ? math_abs(Ax) : math_abs(Bx);
  const T my = math_abs(Ay) > math_abs(By) ? math_abs(Ay) : math_abs(By);
  const T mz = math_abs(Az) > math_abs(Bz) ? math_abs(Az) : math_abs(Bz);
  r.max_x = mx > math_abs(Cx) ? mx : math_abs(Cx);
  r.max_y = my > math_abs(Cy) ? my : math_abs(Cy);
  r.max_z = mz > math_abs(Cz) ? mz : math_abs(Cz);
  return r;
}

// pbrt-v4's conservative bound on the rounding error of t = t_scaled / det (section 6.8.6,
// "Triangles"): from the error of the sheared z (gamma3 max_z), of x and y (gamma5 (max + max_z)),
// of the edge functions, and of their sum and the final products.
template <typename T>
RAYLAB_HD RAYLAB_INLINE T triangle_t_error(const RayTriangle<T>& r) {
  const T delta_z = gamma_bound<T>(3) * r.max_z;
  const T delta_x = gamma_bound<T>(5) * (r.max_x + r.max_z);
  const T delta_y = gamma_bound<T>(5) * (r.max_y + r.max_z);
  const T delta_e =
      T(2) * (gamma_bound<T>(2) * r.max_x * r.max_y + delta_y * r.max_x + delta_x * r.max_y);
  const T au = math_abs(r.U), av = math_abs(r.V), aw = math_abs(r.W);
  const T max_e = au > av ? (au > aw ? au : aw) : (av > aw ? av : aw);
  return T(3) * (gamma_bound<T>(3) * max_e * r.max_z + delta_e * r.max_z + delta_z * max_e) /
         math_abs(r.det);
}

// Watertight ray/triangle (Woop, Benthin and Wald, JCGT 2013): a ray through a shared edge hits
// one of the two triangles, never neither. A hit counts only at t beyond its rounding error
// bound (pbrt-v4): a ray starting on a coplanar neighbour's plane, or on a coincident twin, does
// not meet it at a t that is rounding alone; a shadow ray also needs t below t_max by more than
// the bound.
template <typename P, Query Q = Query::Closest>
RAYLAB_HD RAYLAB_INLINE bool intersect_triangle(const Vec3f& a, const Vec3f& b, const Vec3f& c,
                                                const Ray<typename P::Real>& ray,
                                                typename P::Real t_max, typename P::Real* t_out) {
  using T = typename P::Real;
  const RayTriangle<T> r = ray_triangle(a, b, c, ray);
  // (Woop et al. redo exact zeros in double; we accept zero as inside, which keeps the fp32
  // variants free of double instructions.)
  if ((r.U < T(0) || r.V < T(0) || r.W < T(0)) && (r.U > T(0) || r.V > T(0) || r.W > T(0)))
    return false;
  if (r.det == T(0)) return false;
  const T t = r.t_scaled / r.det;
  if (!(t > T(0) && t < t_max)) return false;
  const T e = triangle_t_error(r);
  if (!(t > e)) return false;
  if (Q == Query::Shadow && !(t + e < t_max)) return false;
  *t_out = t;
  return true;
}

// The point a ray meets a sphere at t, reprojected onto the sphere (pbrt-v4: the point is
// scaled to the radius in the sphere's own frame, which removes t's error from it), with its
// error bound: gamma5 |q| for q = p - c in that frame (the reprojection's dot product, sqrt,
// division and product), then the one rounding of the translation p = q + c, which adds
// u |q + c| <= gamma1 |p| to each coordinate. (pbrt-v4's general transform bound, gamma3
// (|q| + |c|), is for a matrix; for the paper's ground sphere, 1e4 from its centre, it would
// double the offset for nothing.)
template <typename P>
RAYLAB_HD RAYLAB_FORCE_INLINE SurfacePoint<typename P::Real> sphere_point(
    const Vec4f& sphere, const Ray<typename P::Real>& ray, typename P::Real t) {
  using T = typename P::Real;
  const Vec3<T> centre{T(sphere.x), T(sphere.y), T(sphere.z)};
  const T radius = T(sphere.w);
  Vec3<T> local = (ray.origin - centre) + ray.dir * t;
  // One length for the scale to the radius and the normal (the scale in one rounding, r / |q|,
  // which the bound counts).
  const T len = length(local);
  SurfacePoint<T> s;
  s.normal = local * (T(1) / len);
  local = local * (radius / len);
  s.p = local + centre;
  s.error = abs3(local) * gamma_bound<T>(5) + abs3(s.p) * gamma_bound<T>(1);
  return s;
}

// The point a ray meets a triangle at, from its barycentric coordinates (pbrt-v4: the sum
// b0 a + b1 b + b2 c, whose error does not depend on t's): gamma7 (|b0 a| + |b1 b| + |b2 c|).
// The barycentrics are the watertight test's own, recomputed for the one triangle hit; `t` is
// used only if that triangle's edge functions vanish (a hit another test reported, on a ray
// in the plane), with the bound of o + t d.
template <typename P>
RAYLAB_HD RAYLAB_INLINE SurfacePoint<typename P::Real> triangle_point(
    const Vec3f& a, const Vec3f& b, const Vec3f& c, const Ray<typename P::Real>& ray,
    typename P::Real t) {
  using T = typename P::Real;
  const Vec3<T> va(a), vb(b), vc(c);
  const RayTriangle<T> r = ray_triangle(a, b, c, ray);
  SurfacePoint<T> s;
  if (r.det != T(0)) {
    const T inv = T(1) / r.det;
    const T b0 = r.U * inv, b1 = r.V * inv, b2 = r.W * inv;
    s.p = va * b0 + vb * b1 + vc * b2;
    s.error = (abs3(va * b0) + abs3(vb * b1) + abs3(vc * b2)) * gamma_bound<T>(7);
  } else {
    const Vec3<T> d = ray.dir * t;
    s.p = ray.origin + d;
    s.error = (abs3(ray.origin) + abs3(d)) * gamma_bound<T>(7);
  }
  s.normal = normalize(cross(vb - va, vc - va));
  return s;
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
      if (intersect_sphere<P, Query::Shadow>(scene.spheres[i], ray, self, t_max, &t)) return true;
    }
    for (uint32_t i = 0; i < scene.triangle_count; ++i) {
      const uint32_t prim = scene.sphere_count + i;
      if (prim == ray.origin_prim) continue;
      const Vec3u tri = scene.triangles[i];
      T t;
      if (intersect_triangle<P, Query::Shadow>(scene.vertices[tri.x], scene.vertices[tri.y],
                                               scene.vertices[tri.z], ray, t_max, &t))
        return true;
    }
    return false;
  }
};

}  // namespace raylab
