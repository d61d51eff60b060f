// The shading model (docs/model.md): a Whitted-style tracer with Blinn-Phong local shading,
// shadow rays, stratified area lights, reflection and refraction up to a maximum depth, and
// glossy perturbation of both. One source for every variant: P picks the arithmetic
// (precision.h), Accel the intersection structure (BruteForce, or a BVH), Features the scene
// features the code is compiled for (features.h): a kernel specialised for a scene without
// refraction or triangles carries no code for them, and gives the same image.
//
// The ray tree: node 1 is the camera ray, node 2n the reflection of n and 2n+1 its refraction.
// The node number keys the random numbers, so the recursive tracer (trace) and the iterative
// ones (shade_node + combine) draw the same numbers and give the same image.
#pragma once

#include <type_traits>

#include "camera.h"
#include "features.h"
#include "intersect.h"
#include "rng.h"

namespace raylab {

// What one node of the ray tree contributes, and the rays it spawns.
template <typename T>
struct NodeShading {
  bool hit = false;
  Vec3<T> local{};   // background colour on a miss
  T kr = 0, kt = 0;  // weights of the reflected and refracted child
  Ray<T> reflected{}, refracted{};
};

template <typename T>
RAYLAB_HD RAYLAB_INLINE Vec3<T> combine(const NodeShading<T>& n, const Vec3<T>& reflected,
                                        const Vec3<T>& refracted) {
  // Transparency takes its share from the local colour (the paper dropped local shading on
  // transparent materials altogether); reflection adds on top, as the paper's mirrors do.
  Vec3<T> c = n.local * (T(1) - n.kt);
  if (n.kr > T(0)) c += reflected * n.kr;
  if (n.kt > T(0)) c += refracted * n.kt;
  return c;
}

// How many shadow rays of one hit point a batch holds (local_shading below).
constexpr uint32_t kShadowBatchSize = 8;

// Whether Accel traces a hit point's shadow rays together: a host Accel that says so with
// `static constexpr bool kShadowBatches = true` and has
//   template <typename P, typename Sample>
//   static uint32_t occluded_batch(const SceneView&, const Ray<float>& from, const Sample* s,
//                                  uint32_t count);
// which returns bit i set where the ray from `from`'s origin (leaving its origin_prim, inside or
// not) along s[i].to_light is occluded before s[i].dist, for i < count <= kShadowBatchSize. The
// samples come light by light (s[i].light, ascending).
template <typename A, typename = void>
struct TracesShadowBatches : std::false_type {};
template <typename A>
struct TracesShadowBatches<A, std::void_t<decltype(A::kShadowBatches)>>
    : std::bool_constant<A::kShadowBatches> {};

template <typename P, typename Accel = BruteForce, uint32_t Features = kAllFeatures>
struct Tracer {
  using T = typename P::Real;
  using Lit = typename P::Lit;
  static constexpr bool kTriangles = has_feature(Features, kFeatureTriangles);
  static constexpr bool kReflection = has_feature(Features, kFeatureReflection);
  static constexpr bool kRefraction = has_feature(Features, kFeatureRefraction);
  static constexpr bool kGlossy = has_feature(Features, kFeatureGlossy);
  static constexpr bool kDirectional = has_feature(Features, kFeatureDirectionalLight);
  static constexpr bool kSpot = has_feature(Features, kFeatureSpotLight);
  static constexpr bool kArea = has_feature(Features, kFeatureAreaLight);

  const SceneView& scene;
  RngKey key;
  uint32_t max_depth;
  uint64_t rays = 0;  // every ray this tracer shot: camera, secondary and shadow

  RAYLAB_HD Tracer(const SceneView& s, RngKey k, uint32_t depth)
      : scene(s), key(k), max_depth(depth) {}

  // Recursive form: the paper's CPU and CUDA baselines.
  RAYLAB_HD Vec3<T> trace(const Ray<T>& ray, uint32_t depth, uint32_t node) {
    NodeShading<T> n = shade_node(ray, depth, node);
    if (!n.hit) return n.local;
    Vec3<T> reflected{}, refracted{};
    if (n.kr > T(0)) reflected = trace(n.reflected, depth + 1, 2 * node);
    if (n.kt > T(0)) refracted = trace(n.refracted, depth + 1, 2 * node + 1);
    return combine(n, reflected, refracted);
  }

  // Iterative form with no ray tree: each ray carries the product of the weights on its path
  // (combine() is linear: c = local (1 - kt) + kr c_reflected + kt c_refracted), so its local
  // colour is added to the pixel at once, scaled by that weight. Depth first: the reflected
  // child is followed, the refracted one waits on a stack of at most max_depth - 1 entries,
  // which a scene without refraction never uses. Same rays, same node numbers, so the same
  // random numbers as trace(); the sum is only reassociated (float rounding).
  template <uint32_t kMaxPending>
  RAYLAB_HD Vec3<T> trace_weighted(const Ray<T>& camera_ray) {
    struct Pending {
      Ray<T> ray;
      T weight;
      uint32_t depth, node;
    };
    Pending pending[kRefraction ? kMaxPending : 1];
    uint32_t waiting = 0;
    Vec3<T> colour{};
    Ray<T> ray = camera_ray;
    T weight = T(1);
    uint32_t depth = 1, node = 1;
    for (;;) {
      const NodeShading<T> n = shade_node(ray, depth, node);
      if (!n.hit) {
        colour += n.local * weight;
      } else {
        colour += n.local * (weight * (T(1) - n.kt));
        if (kRefraction && n.kt > T(0)) {
          if (n.kr > T(0)) {
            pending[waiting++] = {n.refracted, weight * n.kt, depth + 1, 2 * node + 1};
          } else {
            ray = n.refracted;
            weight *= n.kt;
            ++depth;
            node = 2 * node + 1;
            continue;
          }
        }
        if (n.kr > T(0)) {
          ray = n.reflected;
          weight *= n.kr;
          ++depth;
          node = 2 * node;
          continue;
        }
      }
      if (!kRefraction || waiting == 0) break;
      const Pending& next = pending[--waiting];
      ray = next.ray;
      weight = next.weight;
      depth = next.depth;
      node = next.node;
    }
    return colour;
  }

  // One node: closest hit, local shading, and the child rays (weights zero past max_depth).
  RAYLAB_HD NodeShading<T> shade_node(const Ray<T>& ray, uint32_t depth, uint32_t node) {
    ++rays;
    const Hit<T> hit = Accel::template closest<P>(scene, ray, T(3.0e38f));
    return shade_hit(ray, hit, depth, node);
  }

  // shade_node for a ray whose closest hit is known (a host renderer that traces camera rays in
  // packets, renderers/cpu/tile_tracer.h, counts the ray itself).
  RAYLAB_HD RAYLAB_FORCE_INLINE NodeShading<T> shade_hit(const Ray<T>& ray, const Hit<T>& hit,
                                                         uint32_t depth, uint32_t node) {
    NodeShading<T> out;
    if (!hit.found()) {
      out.local = Vec3<T>(scene.background);
      return out;
    }
    out.hit = true;
    const SurfaceHit h = surface_hit(ray, hit);
    out.local = local_shading(h.sp.p, h.above, h.offset, h.n, ray.dir, hit.prim,
                              h.is_sphere && !h.front, *h.m, node);
    if (depth >= max_depth) return out;
    spawn_children(ray, hit, h, node, &out);
    return out;
  }

  // What the shading needs of a hit: the point with its rounding error bound (intersect.h) and
  // its geometric normal, the normal on the arrival side, the material, and where rays leaving
  // on that side start.
  struct SurfaceHit {
    SurfacePoint<T> sp;
    bool is_sphere, front;
    Vec3<T> n;
    const Material* m;
    T offset;
    Vec3<T> above;
  };

  RAYLAB_HD RAYLAB_FORCE_INLINE SurfaceHit surface_hit(const Ray<T>& ray, const Hit<T>& hit) const {
    SurfacePoint<T> sp;
    uint32_t material;
    const bool is_sphere = !kTriangles || hit.prim < scene.sphere_count;
    if (is_sphere) {
      sp = sphere_point<P>(scene.spheres[hit.prim], ray, hit.t);
      material = scene.sphere_material[hit.prim];
    } else {
      const uint32_t i = hit.prim - scene.sphere_count;
      const Vec3u tri = scene.triangles[i];
      sp = triangle_point<P>(scene.vertices[tri.x], scene.vertices[tri.y], scene.vertices[tri.z],
                             ray, hit.t);
      material = scene.triangle_material[i];
    }
    // Shade the side the ray arrived on. `front` is false inside a sphere or behind a triangle.
    const bool front = dot(sp.normal, ray.dir) < T(0);
    const Vec3<T> n = front ? sp.normal : -sp.normal;
    // Rays leave from outside the point's error box, on the side they leave (docs/model.md,
    // "Spawning rays"): shadow and reflected rays on the arrival side, refracted rays beyond.
    const T offset = offset_distance(n, sp.error);
    const Vec3<T> above = offset_origin(sp.p, n, offset);
    return {sp, is_sphere, front, n, &scene.materials[material], offset, above};
  }

  // The reflected and refracted rays of a hit, with their weights, into *out.
  RAYLAB_HD RAYLAB_FORCE_INLINE void spawn_children(const Ray<T>& ray, const Hit<T>& hit,
                                                    const SurfaceHit& h, uint32_t node,
                                                    NodeShading<T>* out) const {
    const Vec3<T>& p = h.sp.p;
    const Vec3<T>& n = h.n;
    const Material& m = *h.m;
    const Vec3<T> mirror = ray.dir - n * (T(2) * dot(ray.dir, n));
    if (kReflection && m.reflectivity > 0) {
      out->kr = T(m.reflectivity);
      Vec3<T> dir = mirror;
      if (kGlossy && m.glossiness > 0)
        dir = perturb(mirror, n, T(m.glossiness), node, Purpose::GlossyReflection, true);
      // A reflected ray stays on the arrival side: inside a sphere it reflects back inside.
      out->reflected = spawn(h.above, dir, hit.prim, h.is_sphere && !h.front);
    }
    if (kRefraction && m.transparency > 0) {
      out->kt = T(m.transparency);
      // Entering: eta = 1/ior; leaving: eta = ior (the paper's 1.1 is the default ior).
      const T eta = h.front ? T(1) / T(m.ior) : T(m.ior);
      const T cos_i = -dot(ray.dir, n);
      const T k = T(1) - eta * eta * (T(1) - cos_i * cos_i);
      if (k < T(0)) {
        // Total internal reflection: all of it reflects (the paper took sqrt(k < 0): NaN).
        out->refracted = spawn(h.above, mirror, hit.prim, h.is_sphere && !h.front);
      } else {
        Vec3<T> dir = normalize(ray.dir * eta + n * (eta * cos_i - math_sqrt(k)));
        if (kGlossy && m.glossy_transparency > 0)
          dir = perturb(dir, n, T(m.glossy_transparency), node, Purpose::GlossyRefraction, false);
        // The refracted ray crosses the surface: entering a sphere it is inside, leaving it
        // is outside.
        out->refracted =
            spawn(offset_origin(p, -n, h.offset), dir, hit.prim, h.is_sphere && h.front);
      }
    }
  }

  // A ray from `origin` (already offset off its surface) that remembers the primitive it
  // leaves: the own-primitive rules of ray.h still apply on top of the offset.
  RAYLAB_HD static Ray<T> spawn(const Vec3<T>& origin, const Vec3<T>& dir, uint32_t prim,
                                bool inside) {
    Ray<T> r;
    r.origin = origin;
    r.dir = dir;
    r.origin_prim = prim;
    r.origin_inside = inside;
    return r;
  }

  // dir + amount * (2u - 1), u uniform in the unit cube (centred: the paper's (0,1] leaned
  // every glossy ray towards +x+y+z). A perturbation that would cross to the wrong side of the
  // surface is not taken.
  RAYLAB_HD Vec3<T> perturb(const Vec3<T>& dir, const Vec3<T>& n, T amount, uint32_t node,
                            Purpose purpose, bool same_side) const {
    const Random4 r = draw(key, node, purpose);
    const Vec3<T> u(T(to_unit_float(r.v[0])), T(to_unit_float(r.v[1])), T(to_unit_float(r.v[2])));
    const Vec3<T> d = normalize(dir + (u * T(2) - Vec3<T>(T(1))) * amount);
    const bool above = dot(d, n) > T(0);
    return above == same_side ? d : dir;
  }

  // One light sample as the shading sees it: the direction and length of its shadow ray, the
  // radiance it brings, N.L, and the light's index.
  struct LightSample {
    Vec3<T> to_light;
    T dist;
    Vec3<T> radiance;
    T n_dot_l;
    uint32_t light;
  };

  // Sample (sx, sy) of light li (of n_side x n_side; 1 x 1 but for an area light) seen from p,
  // into *s: false when it gives nothing there (below the tangent plane, or N.L <= 0), so needs
  // no shadow ray.
  RAYLAB_HD RAYLAB_FORCE_INLINE bool light_sample(const Light& light, uint32_t li, uint32_t sx,
                                                  uint32_t sy, uint32_t n_side, const Vec3<T>& p,
                                                  T offset, const Vec3<T>& n, uint32_t node,
                                                  LightSample* s) const {
    const bool area = kArea && light.kind == LightKind::Area;
    Vec3<T> to_light;
    T dist = T(3.0e38f);
    Vec3<T> radiance = Vec3<T>(light.color) * T(light.intensity);
    if (kDirectional && light.kind == LightKind::Directional) {
      to_light = -Vec3<T>(light.direction);
    } else {
      Vec3<T> target(light.position);
      if (area) {
        // Stratified: one jittered sample in each of the n x n cells (the paper stepped y by
        // the x index and divided the blocked count by n instead of n*n).
        const T sample_weight = T(1) / T(n_side * n_side);
        const Random4 r =
            draw(key, node, Purpose::AreaLightSample, (li << 12) | (sy * n_side + sx));
        const T u = (T(sx) + T(to_unit_float(r.v[0]))) / T(n_side) - T(0.5);
        const T v = (T(sy) + T(to_unit_float(r.v[1]))) / T(n_side) - T(0.5);
        target = target + Vec3<T>(light.u_axis) * u + Vec3<T>(light.v_axis) * v;
        radiance = radiance * sample_weight;
      }
      const Vec3<T> d = target - p;
      // A light no higher above the point's tangent plane than the point's own error bound
      // lies on the surface at this precision, the light at the point itself included: it
      // gives nothing, as N.L = 0 in that plane (docs/model.md, "Lights at zero distance"),
      // and its direction, undefined at the point, is never formed.
      if (!(dot(n, d) > offset)) return false;
      dist = length(d);
      to_light = d * (T(1) / dist);
      if (!area) radiance = radiance * (T(1) / (dist * dist));
      if (kSpot && light.kind == LightKind::Spot) {
        const T cos_a = -dot(to_light, Vec3<T>(light.direction));
        const T lo = T(light.cos_outer), hi = T(light.cos_inner);
        T f = hi > lo ? (cos_a - lo) / (hi - lo) : (cos_a >= hi ? T(1) : T(0));
        f = f < T(0) ? T(0) : (f > T(1) ? T(1) : f);
        radiance = radiance * (f * f * (T(3) - T(2) * f));
      }
    }
    const T n_dot_l = dot(n, to_light);
    if (n_dot_l <= T(0)) return false;
    *s = {to_light, dist, radiance, n_dot_l, li};
    return true;
  }

  // What a visible light sample adds: Blinn-Phong diffuse and specular, times its radiance.
  RAYLAB_HD RAYLAB_FORCE_INLINE static Vec3<T> lit(const LightSample& s, const Material& m,
                                                   const Vec3<T>& diffuse, const Vec3<T>& specular,
                                                   const Vec3<T>& n, const Vec3<T>& view) {
    Vec3<T> contribution = diffuse * (T(m.kd) * s.n_dot_l);
    if (m.ks > 0) {
      const Vec3<T> h = normalize(s.to_light + view);
      const T n_dot_h = dot(n, h);
      if (n_dot_h > T(0))
        contribution += specular * T(T(m.ks) * math_pow(Lit(n_dot_h), Lit(m.shininess)));
    }
    return contribution * s.radiance;
  }

  // Ambient plus, per light sample that sees the point, Blinn-Phong diffuse and specular.
  // The view vector is the incoming ray's (the paper used the camera's for every bounce).
  // p: the point; above: where its shadow rays start (offset along n); offset: how far the
  // point's error box reaches along n.
  //
  // Over a host Accel that traces a hit point's shadow rays together (TracesShadowBatches,
  // renderers/cpu/bvh8_packet.h), the samples wait in `batch` until it is full or the lights
  // are done, then go as one query, and the visible ones are added in their order: the same sum
  // as one ray at a time. Every other Accel (the GPU's among them) shoots each as it comes.
  RAYLAB_HD Vec3<T> local_shading(const Vec3<T>& p, const Vec3<T>& above, T offset,
                                  const Vec3<T>& n, const Vec3<T>& in_dir, uint32_t prim,
                                  bool inside, const Material& m, uint32_t node) {
    const Vec3<T> diffuse(m.diffuse), specular(m.specular);
    Vec3<T> c = diffuse * Vec3<T>(scene.ambient) * T(m.ka);
    const Vec3<T> view = -in_dir;
    constexpr bool kBatches = TracesShadowBatches<Accel>::value;
    LightSample batch[kBatches ? kShadowBatchSize : 1];
    uint32_t pending = 0;
    for (uint32_t li = 0; li < scene.light_count; ++li) {
      const Light& light = scene.lights[li];
      const uint32_t n_side = kArea && light.kind == LightKind::Area ? light.samples : 1;
      for (uint32_t sy = 0; sy < n_side; ++sy) {
        for (uint32_t sx = 0; sx < n_side; ++sx) {
          LightSample s;
          if (!light_sample(light, li, sx, sy, n_side, p, offset, n, node, &s)) continue;
          // Shadow rays stop at the light: occluders behind it cast no shadow (the paper
          // tested every object at any distance).
          ++rays;
          if constexpr (kBatches) {
            batch[pending++] = s;
            if (pending == kShadowBatchSize)
              add_visible(batch, &pending, above, prim, inside, m, n, view, &c);
          } else {
            if (Accel::template occluded<P>(scene, spawn(above, s.to_light, prim, inside), s.dist))
              continue;
            c += lit(s, m, diffuse, specular, n, view);
          }
        }
      }
    }
    if constexpr (kBatches)
      if (pending > 0) add_visible(batch, &pending, above, prim, inside, m, n, view, &c);
    return c;
  }

  // A batch's shadow rays traced together (host only: see TracesShadowBatches), and what each
  // visible sample adds, added to *c in the samples' order (so the sum rounds as one ray at a
  // time does); empties the batch.
  void add_visible(const LightSample* batch, uint32_t* count, const Vec3<T>& above, uint32_t prim,
                   bool inside, const Material& m, const Vec3<T>& n, const Vec3<T>& view,
                   Vec3<T>* c) const {
    const Vec3<T> diffuse(m.diffuse), specular(m.specular);
    const uint32_t occluded = Accel::template occluded_batch<P>(
        scene, spawn(above, Vec3<T>(), prim, inside), batch, *count);
    for (uint32_t i = 0; i < *count; ++i)
      if (!((occluded >> i) & 1u)) *c += lit(batch[i], m, diffuse, specular, n, view);
    *count = 0;
  }
};

// The deepest path trace_weighted() is compiled for (its refraction stack holds depth - 1 rays).
constexpr uint32_t kWeightedMaxDepth = 16;

// How a sample's ray tree is walked: the recursion of the paper, or trace_weighted().
enum class PathWalk { Recursive, Weighted };

// One pixel: the mean of its samples. The same function for every variant that renders a
// pixel per thread.
template <typename P, typename Accel = BruteForce, uint32_t Features = kAllFeatures,
          PathWalk Walk = PathWalk::Recursive>
RAYLAB_HD Vec3<typename P::Real> render_pixel(const SceneView& scene, uint32_t width,
                                              uint32_t height, uint32_t x, uint32_t y, uint32_t spp,
                                              uint32_t max_depth, uint64_t seed, uint64_t* rays) {
  using T = typename P::Real;
  Vec3<T> sum{};
  for (uint32_t s = 0; s < spp; ++s) {
    const RngKey key{seed, y * width + x, s};
    Tracer<P, Accel, Features> tracer(scene, key, max_depth);
    const Ray<T> ray = camera_ray<P>(scene.camera, width, height, x, y, spp, key);
    if constexpr (Walk == PathWalk::Weighted)
      sum += tracer.template trace_weighted<kWeightedMaxDepth>(ray);
    else
      sum += tracer.trace(ray, 1, 1);
    *rays += tracer.rays;
  }
  return sum * (T(1) / T(spp));
}

}  // namespace raylab
