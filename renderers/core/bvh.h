// A bounding volume hierarchy over the scene's spheres and triangles, host and device, and the
// `BvhAccel` policy that lets the shared tracer (tracer.h) traverse it instead of testing every
// primitive (BruteForce, intersect.h). Built on the host by renderers/scene/bvh_build.h; the
// tracer finds it through SceneView::bvh_nodes / bvh_prims / bvh_node_count.
//
// Same image as BruteForce: every primitive test is BruteForce's own (intersect_sphere,
// intersect_triangle, the same self-intersection rules), the box test is conservative (it may
// visit a box the ray misses, never skip one whose primitive BruteForce would report), and equal
// t is resolved towards the lower primitive id, which is the primitive BruteForce's ordered loop
// keeps. So closest() returns BruteForce's (t, prim) exactly, in any precision.
#pragma once

#include <cmath>
#include <cstdint>

#include "features.h"
#include "intersect.h"

namespace raylab {

// One node, 32 B: the box as two float triples, each followed by a uint32, so each half is one
// aligned 16-byte vector (one 128-bit load on the GPU) and the node is one 32-byte memory sector
// (alignas(32): a node never straddles two sectors; two nodes are one 64-byte cache line, and
// children are adjacent, so a traversal step that tests both children reads one line).
//   count == 0: interior; first = index of the left child, the right child is first + 1.
//   count  > 0: leaf; prim_indices[first .. first + count) are its primitive ids.
// Floats rather than the precision's Real: the scene's records are floats, and the build pads
// each box outwards (bvh_build.cpp) so a float box still contains what a double test finds.
struct alignas(32) BvhNode {
  Vec3f lo;
  uint32_t first = 0;
  Vec3f hi;
  uint32_t count = 0;
};
static_assert(sizeof(BvhNode) == 32, "BvhNode is one 32 B record");

// A non-owning view of a built hierarchy: node 0 is the root; prim_indices holds primitive ids
// as in intersect.h (spheres 0..S-1, triangles S..S+T-1).
struct BvhView {
  const BvhNode* nodes = nullptr;
  const uint32_t* prim_indices = nullptr;
  uint32_t node_count = 0;
};

RAYLAB_HD RAYLAB_INLINE BvhView bvh_view(const SceneView& scene) {
  return {scene.bvh_nodes, scene.bvh_prims, scene.bvh_node_count};
}
RAYLAB_HD RAYLAB_INLINE void attach_bvh(SceneView& scene, const BvhView& bvh) {
  scene.bvh_nodes = bvh.nodes;
  scene.bvh_prims = bvh.prim_indices;
  scene.bvh_node_count = bvh.node_count;
}

// The SAH builder keeps every leaf at depth <= kBvhMaxDepth (root at depth 0), and a traversal
// holds at most one deferred node per level above the current one, so this stack never
// overflows. An LBVH (lbvh.h) is deeper: at most 63 levels (31 key bits, then 32 bits of
// position that break ties), so its traversal takes kLbvhStackSize.
constexpr uint32_t kBvhMaxDepth = 32;
constexpr uint32_t kBvhStackSize = kBvhMaxDepth;
constexpr uint32_t kLbvhStackSize = 64;

// Relative widening of the slab interval: covers the rounding of the box test itself (a few
// ulps of t) and the primitive tests' rounding relative to the distance from the ray origin
// (about 10 ulps of it sideways: a computed hit on a ray that truly misses by that much). Float
// ulp is 6e-8, so 1e-5 is over 100 of them; the box padding of the build covers the errors
// relative to the primitive's size and position.
constexpr float kBvhMargin = 1e-5f;

#ifdef __CUDACC__
// A node from its two 16-byte halves, as the device loads it.
__device__ __forceinline__ BvhNode node_from_halves(const float4& a, const float4& b) {
  BvhNode n;
  n.lo = Vec3f(a.x, a.y, a.z);
  n.first = __float_as_uint(a.w);
  n.hi = Vec3f(b.x, b.y, b.z);
  n.count = __float_as_uint(b.w);
  return n;
}
#endif

// A node read. On the device: two 16-byte loads through the read-only path (the tree does not
// change while a kernel runs), where a plain read may be split into 4-byte loads.
RAYLAB_HD RAYLAB_INLINE BvhNode load_node(const BvhNode* nodes, uint32_t index) {
#ifdef __CUDA_ARCH__
  const float4* p = reinterpret_cast<const float4*>(nodes + index);
  return node_from_halves(__ldg(p), __ldg(p + 1));
#else
  return nodes[index];
#endif
}

RAYLAB_HD RAYLAB_INLINE float bvh_next_up(float x) {
  return nextafterf(x, INFINITY);
}
RAYLAB_HD RAYLAB_INLINE double bvh_next_up(double x) {
  return ::nextafter(x, double(INFINITY));
}

// The next deferred node of a closest-hit traversal: popped until one whose entry is not beyond
// the best hit so far (t), into *node; false once the stack is empty. A deferred node entered
// beyond the best hit cannot hold a nearer one.
template <typename T>
RAYLAB_HD RAYLAB_INLINE bool pop_nearer(const uint32_t* stack_node, const T* stack_entry,
                                        uint32_t* sp, T t, uint32_t* node) {
  while (*sp > 0) {
    --*sp;
    if (stack_entry[*sp] <= t) {
      *node = stack_node[*sp];
      return true;
    }
  }
  return false;
}

template <typename T>
struct BvhRay {
  Vec3<T> origin;
  Vec3<T> inv_dir;

  // A zero direction component gets a large finite inverse instead of infinity, so (lo - o) *
  // inv is never 0 * inf = NaN; the slab of that axis then spans all t or none, as it should.
  RAYLAB_HD static T safe_inverse(T d) {
    const T big = sizeof(T) == 4 ? T(1e30f) : T(1e300);
    const T inv = T(1) / d;
    if (math_abs(inv) <= big) return inv;
    return d < T(0) ? -big : big;  // d == 0: either sign gives the same slab
  }
  RAYLAB_HD explicit BvhRay(const Ray<T>& ray)
      : origin(ray.origin),
        inv_dir(safe_inverse(ray.dir.x), safe_inverse(ray.dir.y), safe_inverse(ray.dir.z)) {}

  // Slab test, conservative: true when the widened interval [entry, exit] meets [0, t_limit],
  // with the entry (clamped at 0 it is not) in *t_entry for near-first ordering and culling.
  // Composed of the three steps below, which a wide traversal runs axis by axis over its
  // children's boxes (bvh4_lane.h): the same operations in the same order, so the same answer.
  RAYLAB_HD bool hits(const BvhNode& n, T t_limit, T* t_entry) const {
    T tn, tf;
    first_slab(n.lo.x, n.hi.x, 0, &tn, &tf);
    next_slab(n.lo.y, n.hi.y, 1, &tn, &tf);
    next_slab(n.lo.z, n.hi.z, 2, &tn, &tf);
    return accept(tn, tf, t_limit, t_entry);
  }

  RAYLAB_HD RAYLAB_INLINE T axis_origin(int axis) const {
    return axis == 0 ? origin.x : axis == 1 ? origin.y : origin.z;
  }
  RAYLAB_HD RAYLAB_INLINE T axis_inverse(int axis) const {
    return axis == 0 ? inv_dir.x : axis == 1 ? inv_dir.y : inv_dir.z;
  }
  // The x slab: the interval [tn, tf] of t between the planes lo and hi.
  RAYLAB_HD RAYLAB_INLINE void first_slab(float lo, float hi, int axis, T* tn, T* tf) const {
    const T o = axis_origin(axis), inv = axis_inverse(axis);
    const T t0 = (T(lo) - o) * inv, t1 = (T(hi) - o) * inv;
    *tn = t0 < t1 ? t0 : t1;
    *tf = t0 < t1 ? t1 : t0;
  }
  // The y and z slabs: the interval narrowed to theirs.
  RAYLAB_HD RAYLAB_INLINE void next_slab(float lo, float hi, int axis, T* tn, T* tf) const {
    const T o = axis_origin(axis), inv = axis_inverse(axis);
    const T t0 = (T(lo) - o) * inv, t1 = (T(hi) - o) * inv;
    *tn = (t0 < t1 ? t0 : t1) > *tn ? (t0 < t1 ? t0 : t1) : *tn;
    *tf = (t0 < t1 ? t1 : t0) < *tf ? (t0 < t1 ? t1 : t0) : *tf;
  }
  // The widened interval against [0, t_limit].
  RAYLAB_HD RAYLAB_INLINE static bool accept(T tn, T tf, T t_limit, T* t_entry) {
    const T atn = math_abs(tn), atf = math_abs(tf);
    const T m = T(kBvhMargin) * (atn > atf ? atn : atf);
    tn -= m;
    tf += m;
    // Written so that a NaN (inf - inf in the widening of an unbounded slab) accepts.
    if (tn > tf || tf < T(0) || tn > t_limit) return false;
    *t_entry = tn;
    return true;
  }
};

// Features: the scene features the traversal is compiled for (features.h); without triangles
// every primitive is a sphere and the triangle test is not compiled in. StackSize: at least the
// tree's depth (kBvhStackSize for the SAH builder's trees, kLbvhStackSize for any).
template <uint32_t Features = kAllFeatures, uint32_t StackSize = kBvhStackSize>
struct BvhAccelT {
  // Primitive `prim` against the ray, with BruteForce's rules; t in (0, t_max) into *t. Q: the
  // query's rules near the ray's ends (intersect.h), BruteForce's for each of its queries.
  template <typename P, Query Q = Query::Closest>
  RAYLAB_HD RAYLAB_INLINE static bool test_primitive(const SceneView& scene,
                                                     const Ray<typename P::Real>& ray,
                                                     uint32_t prim, typename P::Real t_max,
                                                     typename P::Real* t) {
    if (prim == ray.origin_prim && (prim >= scene.sphere_count || !ray.origin_inside)) return false;
    if (!has_feature(Features, kFeatureTriangles) || prim < scene.sphere_count)
      return intersect_sphere<P, Q>(scene.spheres[prim], ray, prim == ray.origin_prim, t_max, t);
    const Vec3u tri = scene.triangles[prim - scene.sphere_count];
    return intersect_triangle<P, Q>(scene.vertices[tri.x], scene.vertices[tri.y],
                                    scene.vertices[tri.z], ray, t_max, t);
  }

  template <typename P>
  RAYLAB_HD static Hit<typename P::Real> closest(const SceneView& scene,
                                                 const Ray<typename P::Real>& ray,
                                                 typename P::Real t_max) {
    using T = typename P::Real;
    if (scene.bvh_node_count == 0) return BruteForce::template closest<P>(scene, ray, t_max);
    const BvhNode* nodes = scene.bvh_nodes;
    const BvhRay<T> box_ray(ray);
    Hit<T> hit{t_max, kNoPrimitive};
    // A primitive test accepts t < limit: t_max at first (as BruteForce), then the float after
    // the best t, so an equal t is seen and the lower primitive id kept, as BruteForce keeps it.
    T limit = t_max;
    uint32_t stack_node[StackSize];
    T stack_entry[StackSize];
    uint32_t sp = 0;
    T entry;
    if (!box_ray.hits(load_node(nodes, 0), hit.t, &entry)) return hit;
    uint32_t node = 0;
    for (;;) {
      const BvhNode n = load_node(nodes, node);
      if (n.count > 0) {
        for (uint32_t k = 0; k < n.count; ++k) {
          const uint32_t prim = scene.bvh_prims[n.first + k];
          T t;
          if (test_primitive<P>(scene, ray, prim, limit, &t) &&
              (t < hit.t || (t == hit.t && prim < hit.prim))) {
            hit = {t, prim};
            limit = bvh_next_up(t);
          }
        }
      } else {
        const uint32_t left = n.first, right = n.first + 1;
        T entry_l, entry_r;
        const bool hit_l = box_ray.hits(load_node(nodes, left), hit.t, &entry_l);
        const bool hit_r = box_ray.hits(load_node(nodes, right), hit.t, &entry_r);
        if (hit_l && hit_r) {
          const bool left_first = entry_l <= entry_r;
          stack_node[sp] = left_first ? right : left;
          stack_entry[sp] = left_first ? entry_r : entry_l;
          ++sp;
          node = left_first ? left : right;
          continue;
        }
        if (hit_l || hit_r) {
          node = hit_l ? left : right;
          continue;
        }
      }
      // Next deferred node whose entry is still not beyond the best hit.
      if (!pop_nearer(stack_node, stack_entry, &sp, hit.t, &node)) break;
    }
    return hit;
  }

  // Any hit before t_max: stops at the first.
  template <typename P>
  RAYLAB_HD static bool occluded(const SceneView& scene, const Ray<typename P::Real>& ray,
                                 typename P::Real t_max) {
    using T = typename P::Real;
    if (scene.bvh_node_count == 0) return BruteForce::template occluded<P>(scene, ray, t_max);
    const BvhNode* nodes = scene.bvh_nodes;
    const BvhRay<T> box_ray(ray);
    uint32_t stack[StackSize];
    uint32_t sp = 0;
    T entry;
    if (!box_ray.hits(load_node(nodes, 0), t_max, &entry)) return false;
    uint32_t node = 0;
    for (;;) {
      const BvhNode n = load_node(nodes, node);
      if (n.count > 0) {
        for (uint32_t k = 0; k < n.count; ++k) {
          T t;
          if (test_primitive<P, Query::Shadow>(scene, ray, scene.bvh_prims[n.first + k], t_max, &t))
            return true;
        }
      } else {
        const uint32_t left = n.first, right = n.first + 1;
        T entry_l, entry_r;
        const bool hit_l = box_ray.hits(load_node(nodes, left), t_max, &entry_l);
        const bool hit_r = box_ray.hits(load_node(nodes, right), t_max, &entry_r);
        if (hit_l && hit_r) {
          const bool left_first = entry_l <= entry_r;
          stack[sp++] = left_first ? right : left;
          node = left_first ? left : right;
          continue;
        }
        if (hit_l || hit_r) {
          node = hit_l ? left : right;
          continue;
        }
      }
      if (sp == 0) break;
      node = stack[--sp];
    }
    return false;
  }
};

using BvhAccel = BvhAccelT<>;

}  // namespace raylab
