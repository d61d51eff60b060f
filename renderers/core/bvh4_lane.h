// The 4-wide BVH (bvh_wide_node.h) traversed one ray a thread: the GPU's form of
// renderers/cpu/bvh4.h, whose SIMD lanes test the four boxes of one ray at once. Here each
// thread tests its node's four boxes itself, axis by axis, so a warp's 32 rays take one step of
// the tree together where the binary tree takes about two (docs/fast-variants.md measures what
// that gives). Host and device: the host runs it in the tests.
//
// The exactness contract of bvh.h holds: each child box is the binary tree's own, tested by the
// binary traversal's own operations (BvhRay's steps); the primitive tests are BvhAccelT's; a
// primitive test accepts t below the float after the best t and an equal t keeps the lower id. So
// closest() returns BruteForce's (t, primitive) exactly, in any order of visits.
#pragma once

#include <cstdint>

#include "bvh.h"
#include "bvh_wide_node.h"

namespace raylab {

// A node as the traversal reads it: one plane of four floats (bvh_wide_node.h: plane 2a the
// children's low bounds on axis a, 2a + 1 their high ones), or the child references and the
// mask. On the device each is one 16-byte load through the read-only path; read axis by axis,
// so that one axis's two planes are live at a time, not the node's 32 words.
struct Bvh4Plane {
  float v[4];
};

RAYLAB_HD RAYLAB_INLINE Bvh4Plane load_bvh4_plane(const Bvh4Node* nodes, uint32_t index,
                                                  int plane) {
#ifdef __CUDA_ARCH__
  const float4 q = __ldg(reinterpret_cast<const float4*>(nodes + index) + plane);
  return {{q.x, q.y, q.z, q.w}};
#else
  const float* b = nodes[index].bounds[plane];
  return {{b[0], b[1], b[2], b[3]}};
#endif
}

struct Bvh4Refs {
  uint32_t child[4];
  uint32_t mask;
};

RAYLAB_HD RAYLAB_INLINE Bvh4Refs load_bvh4_refs(const Bvh4Node* nodes, uint32_t index) {
#ifdef __CUDA_ARCH__
  const float4* p = reinterpret_cast<const float4*>(nodes + index);
  const uint4 r = __ldg(reinterpret_cast<const uint4*>(p + 6));
  return {{r.x, r.y, r.z, r.w}, __ldg(reinterpret_cast<const unsigned int*>(p + 7))};
#else
  const Bvh4Node& n = nodes[index];
  return {{n.child[0], n.child[1], n.child[2], n.child[3]}, n.mask};
#endif
}

// The four boxes of node `index` against the ray: bit k set when child k is in the node and its
// box meets [0, t_limit], with its entry t in entry[k]. Each box gets BvhRay::hits's very
// operations (its first_slab, next_slab and accept), run axis by axis over the four.
template <typename T>
RAYLAB_HD RAYLAB_INLINE uint32_t bvh4_hits(const BvhRay<T>& box_ray, const Bvh4Node* nodes,
                                           uint32_t index, uint32_t mask, T t_limit, T entry[4]) {
  T tn[4], tf[4];
  {
    const Bvh4Plane lo = load_bvh4_plane(nodes, index, 0), hi = load_bvh4_plane(nodes, index, 1);
    for (int k = 0; k < 4; ++k) box_ray.first_slab(lo.v[k], hi.v[k], 0, &tn[k], &tf[k]);
  }
  for (int a = 1; a < 3; ++a) {
    const Bvh4Plane lo = load_bvh4_plane(nodes, index, 2 * a),
                    hi = load_bvh4_plane(nodes, index, 2 * a + 1);
    for (int k = 0; k < 4; ++k) box_ray.next_slab(lo.v[k], hi.v[k], a, &tn[k], &tf[k]);
  }
  uint32_t in = 0;
  for (int k = 0; k < 4; ++k)
    if (((mask >> k) & 1u) && BvhRay<T>::accept(tn[k], tf[k], t_limit, &entry[k])) in |= 1u << k;
  return in;
}

// One child reference with the entry t of its box, for ordering.
template <typename T>
struct Bvh4Candidate {
  T entry;
  uint32_t ref;
};

RAYLAB_HD RAYLAB_INLINE uint32_t popcount4(uint32_t bits) {
  return (bits & 1u) + ((bits >> 1) & 1u) + ((bits >> 2) & 1u) + ((bits >> 3) & 1u);
}

template <typename T>
RAYLAB_HD RAYLAB_INLINE void order_pair(Bvh4Candidate<T>& a, Bvh4Candidate<T>& b) {
  if (b.entry < a.entry) {
    const Bvh4Candidate<T> t = a;
    a = b;
    b = t;
  }
}

// The Accel policy (tracer.h) over SceneView's bvh4_nodes, with the binary tree's primitive list
// (bvh_prims: the collapse keeps it). Without a wide tree it is BvhAccelT, which without a
// binary one is BruteForce.
template <uint32_t Features = kAllFeatures>
struct Bvh4LaneAccelT {
  using Binary = BvhAccelT<Features>;
  static constexpr uint32_t kStackSize = kBvhWideStackSize<4>;

  template <typename P>
  RAYLAB_HD static Hit<typename P::Real> closest(const SceneView& scene,
                                                 const Ray<typename P::Real>& ray,
                                                 typename P::Real t_max) {
    using T = typename P::Real;
    if (scene.bvh4_node_count == 0) return Binary::template closest<P>(scene, ray, t_max);
    const BvhRay<T> box_ray(ray);
    Hit<T> hit{t_max, kNoPrimitive};
    T limit = t_max;  // as BvhAccelT: t_max, then the float after the best t
    uint32_t stack_ref[kStackSize];
    T stack_entry[kStackSize];
    uint32_t sp = 0;
    uint32_t ref = 0;  // the root: always an interior node
    for (;;) {
      if (bvh4_is_leaf(ref)) {
        const uint32_t first = bvh4_leaf_first(ref), end = first + bvh4_leaf_count(ref);
        for (uint32_t k = first; k < end; ++k) {
          const uint32_t prim = scene.bvh_prims[k];
          T t;
          if (Binary::template test_primitive<P>(scene, ray, prim, limit, &t) &&
              (t < hit.t || (t == hit.t && prim < hit.prim))) {
            hit = {t, prim};
            limit = bvh_next_up(t);
          }
        }
      } else {
        const Bvh4Refs r = load_bvh4_refs(scene.bvh4_nodes, ref);
        T entry[4] = {};
        const uint32_t in = bvh4_hits(box_ray, scene.bvh4_nodes, ref, r.mask, hit.t, entry);
        // Each child that is hit, with its entry; a miss sorts last (+inf) and is not counted.
        // A NaN entry (an accepted box whose widening met inf - inf) sorts first, as -inf, and is
        // never culled: conservative.
        Bvh4Candidate<T> q[4];
        for (int k = 0; k < 4; ++k) {
          const bool hit_k = (in >> k) & 1u;
          q[k] = {hit_k ? (entry[k] == entry[k] ? entry[k] : T(-INFINITY)) : T(INFINITY),
                  r.child[k]};
        }
        const uint32_t count = popcount4(in);
        if (count > 0) {
          // Near first: a sorting network of four, the nearest into q[0].
          order_pair(q[0], q[1]);
          order_pair(q[2], q[3]);
          order_pair(q[0], q[2]);
          order_pair(q[1], q[3]);
          order_pair(q[1], q[2]);
          // The others deferred, the farthest first, so the next nearest pops next. The stack
          // holds them all: kBvhWideStackSize's bound.
          for (uint32_t i = 3; i > 0; --i)
            if (i < count) {
              stack_ref[sp] = q[i].ref;
              stack_entry[sp] = q[i].entry;
              ++sp;
            }
          ref = q[0].ref;
          continue;
        }
      }
      // Next deferred reference whose entry is still not beyond the best hit.
      if (!pop_nearer(stack_ref, stack_entry, &sp, hit.t, &ref)) break;
    }
    return hit;
  }

  // Any hit before t_max: stops at the first. A node's leaf children are tested at once (an
  // occluder ends the query); of its interior children the nearest is next, the others wait.
  template <typename P>
  RAYLAB_HD static bool occluded(const SceneView& scene, const Ray<typename P::Real>& ray,
                                 typename P::Real t_max) {
    using T = typename P::Real;
    if (scene.bvh4_node_count == 0) return Binary::template occluded<P>(scene, ray, t_max);
    const BvhRay<T> box_ray(ray);
    uint32_t stack[kStackSize];
    uint32_t sp = 0;
    uint32_t node = 0;
    for (;;) {
      const Bvh4Refs r = load_bvh4_refs(scene.bvh4_nodes, node);
      T entries[4] = {};
      const uint32_t in = bvh4_hits(box_ray, scene.bvh4_nodes, node, r.mask, t_max, entries);
      uint32_t next = ~0u;
      T next_entry = T(0);
      for (int k = 0; k < 4; ++k) {
        if (!((in >> k) & 1u)) continue;
        const T entry = entries[k];
        const uint32_t ref = r.child[k];
        if (bvh4_is_leaf(ref)) {
          const uint32_t first = bvh4_leaf_first(ref), end = first + bvh4_leaf_count(ref);
          for (uint32_t i = first; i < end; ++i) {
            T t;
            if (Binary::template test_primitive<P, Query::Shadow>(scene, ray, scene.bvh_prims[i],
                                                                  t_max, &t))
              return true;
          }
        } else if (next == ~0u) {
          next = ref;
          next_entry = entry;
        } else if (entry < next_entry) {
          stack[sp++] = next;
          next = ref;
          next_entry = entry;
        } else {
          stack[sp++] = ref;
        }
      }
      if (next != ~0u) {
        node = next;
        continue;
      }
      if (sp == 0) break;
      node = stack[--sp];
    }
    return false;
  }
};

using Bvh4LaneAccel = Bvh4LaneAccelT<>;

}  // namespace raylab
