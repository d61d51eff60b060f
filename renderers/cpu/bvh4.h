// Wide BVHs for the CPU: the binned-SAH binary tree (renderers/scene/bvh_build.h) collapsed
// into nodes of up to four children (renderers/cpu/bvh4_build.h), whose four boxes one SSE test
// checks at once, or of up to eight, whose eight boxes one AVX2 test checks; and `Bvh4AccelT`,
// the Accel policy (tracer.h) that traverses either. Host only, float rays only (cpu-bvh's
// arithmetic). SSE2 is in every x86-64 CPU; the 8-wide traversal is compiled for AVX2 alone
// (#pragma GCC target below, no FMA: a fused multiply-add would round differently) and is used
// only where the CPU has AVX2 (bvh4_build.h picks).
//
// The exactness contract of bvh.h holds unchanged, so closest() returns BruteForce's (t, prim)
// exactly and the image is cpu-omp's, bit for bit:
//   - the child boxes are the binary tree's own node boxes (the collapse only skips the boxes
//     between them, which contain them), and the SSE box test computes, lane by lane, the very
//     float operations of BvhRay<float>::hits (bvh.h): the same slabs, the same kBvhMargin
//     widening, the same comparisons, so the same answer, a NaN accepting as there;
//   - every primitive test is BvhAccelT's test_primitive, which is BruteForce's own tests and
//     self-intersection rules;
//   - an equal t resolves to the lower primitive id, as BvhAccelT does it.
#pragma once

#include <emmintrin.h>
#include <immintrin.h>

#include <cstdint>
#include <type_traits>

#include "renderers/core/bvh.h"
#include "renderers/core/bvh_wide_node.h"

namespace raylab {

constexpr uint32_t kBvh4StackSize = kBvhWideStackSize<4>;

// A float ray prepared for the SSE box test: origin and BvhRay's safe inverse direction in all
// four lanes, and for each axis which plane the ray meets first (the low one when the inverse
// direction is positive). With lo <= hi the low plane's t is then the smaller of the two, which
// is what BvhRay<float>::hits takes by comparison: inv is never 0 and never infinite and no
// bound is NaN, so no slab t is NaN and the two ways give the same floats (up to the sign of a
// zero, which no comparison below sees).
struct Bvh4Ray {
  using Node = Bvh4Node;
  __m128 origin[3];
  __m128 inv_dir[3];
  uint32_t near_plane[3];  // 2a or 2a + 1
  uint32_t far_plane[3];

  explicit Bvh4Ray(const Ray<float>& ray) {
    const BvhRay<float> r(ray);
    const float o[3] = {r.origin.x, r.origin.y, r.origin.z};
    const float inv[3] = {r.inv_dir.x, r.inv_dir.y, r.inv_dir.z};
    for (uint32_t a = 0; a < 3; ++a) {
      origin[a] = _mm_set1_ps(o[a]);
      inv_dir[a] = _mm_set1_ps(inv[a]);
      near_plane[a] = 2 * a + (inv[a] < 0.0f ? 1 : 0);
      far_plane[a] = 2 * a + (inv[a] < 0.0f ? 0 : 1);
    }
  }

  // The far end of the interval a box must meet, in every lane (set once a query, and again
  // when the best hit moves).
  __m128 t_limit = _mm_set1_ps(0.0f);
  void set_limit(float t) { t_limit = _mm_set1_ps(t); }
  uint32_t hits(const Bvh4Node& n, float t, float* entries) {
    set_limit(t);
    return hits(n, entries);
  }

  // The four children's boxes at once, conservative as BvhRay<float>::hits: bit k set when the
  // widened interval of child k meets [0, t_limit]; entries (16-byte aligned) gets each lane's
  // widened entry t for near-first ordering and culling.
  uint32_t hits(const Bvh4Node& n, float* entries) const {
    const __m128 tn_x =
        _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.bounds[near_plane[0]]), origin[0]), inv_dir[0]);
    const __m128 tf_x =
        _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.bounds[far_plane[0]]), origin[0]), inv_dir[0]);
    const __m128 tn_y =
        _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.bounds[near_plane[1]]), origin[1]), inv_dir[1]);
    const __m128 tf_y =
        _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.bounds[far_plane[1]]), origin[1]), inv_dir[1]);
    const __m128 tn_z =
        _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.bounds[near_plane[2]]), origin[2]), inv_dir[2]);
    const __m128 tf_z =
        _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.bounds[far_plane[2]]), origin[2]), inv_dir[2]);
    // bvh.h: tn = y > tn ? y : tn, tf = y < tf ? y : tf, axis by axis. MAXPS(a, b) is exactly
    // a > b ? a : b and MINPS(a, b) a < b ? a : b, NaN included.
    __m128 tn = _mm_max_ps(tn_z, _mm_max_ps(tn_y, tn_x));
    __m128 tf = _mm_min_ps(tf_z, _mm_min_ps(tf_y, tf_x));
    const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
    const __m128 atn = _mm_and_ps(tn, abs_mask), atf = _mm_and_ps(tf, abs_mask);
    const __m128 m = _mm_mul_ps(_mm_set1_ps(kBvhMargin), _mm_max_ps(atf, atn));
    tn = _mm_sub_ps(tn, m);
    tf = _mm_add_ps(tf, m);
    // Rejected when tn > tf, tf < 0 or tn > t_limit: ordered comparisons, so a NaN accepts.
    const __m128 reject =
        _mm_or_ps(_mm_or_ps(_mm_cmpgt_ps(tn, tf), _mm_cmplt_ps(tf, _mm_setzero_ps())),
                  _mm_cmpgt_ps(tn, t_limit));
    _mm_store_ps(entries, tn);
    return ~uint32_t(_mm_movemask_ps(reject)) & n.mask;
  }
};

// The traversal of a W-wide tree, for WideRay = Bvh4Ray (SSE) or Bvh8Ray (AVX2). As BvhAccelT
// (bvh.h): a primitive test accepts t < limit, t_max at first, then the float after the best t,
// so an equal t is seen and the lower primitive id kept; children near first; a deferred child
// whose entry is beyond the best hit is dropped.
//
// From the subtree of reference `start` (a node or a leaf; 0, the root, for a whole query) with
// the best hit so far `hit` ({t_max, kNoPrimitive} for none): the packet traversal
// (bvh8_packet.h) hands the lanes it has left few of to this one, each with its own best hit.
template <typename WideRay, uint32_t Features, typename P>
inline Hit<float> wide_closest_from(const SceneView& scene, const typename WideRay::Node* nodes,
                                    const uint32_t* prims, const Ray<float>& ray, float t_max,
                                    uint32_t start, Hit<float> hit) {
  constexpr uint32_t W = WideRay::Node::kWidth;
  WideRay box_ray(ray);
  box_ray.set_limit(hit.t);  // the box test culls beyond the best hit: hit.t
  float limit = hit.found() ? bvh_next_up(hit.t) : t_max;
  uint32_t stack_ref[kBvhWideStackSize<W>];
  float stack_entry[kBvhWideStackSize<W>];
  uint32_t sp = 0;
  uint32_t ref = start;
  alignas(32) float entries[W];
  for (;;) {
    if (bvh4_is_leaf(ref)) {
      const uint32_t first = bvh4_leaf_first(ref), end = first + bvh4_leaf_count(ref);
      for (uint32_t k = first; k < end; ++k) {
        const uint32_t prim = prims[k];
        float t;
        if (BvhAccelT<Features>::template test_primitive<P>(scene, ray, prim, limit, &t) &&
            (t < hit.t || (t == hit.t && prim < hit.prim))) {
          hit = {t, prim};
          limit = bvh_next_up(t);
          box_ray.set_limit(t);
        }
      }
    } else {
      const typename WideRay::Node& n = nodes[ref];
      uint32_t mask = box_ray.hits(n, entries);
      if (mask != 0) {
        const uint32_t a = uint32_t(__builtin_ctz(mask));
        mask &= mask - 1;
        if (mask == 0) {  // one child hit: go on with it
          ref = n.child[a];
          continue;
        }
        const uint32_t b = uint32_t(__builtin_ctz(mask));
        mask &= mask - 1;
        if (mask == 0) {  // two: the nearer now, the other deferred
          const bool a_first = entries[a] <= entries[b];
          const uint32_t near = a_first ? a : b, far = a_first ? b : a;
          stack_ref[sp] = n.child[far];
          stack_entry[sp] = entries[far];
          ++sp;
          ref = n.child[near];
          continue;
        }
        // More: sorted by entry, the farthest pushed first so the nearest pops next.
        uint32_t order[W] = {a, b};
        uint32_t count = 2;
        while (mask != 0) {
          order[count++] = uint32_t(__builtin_ctz(mask));
          mask &= mask - 1;
        }
        for (uint32_t i = 1; i < count; ++i) {
          const uint32_t k = order[i];
          uint32_t j = i;
          for (; j > 0 && entries[order[j - 1]] > entries[k]; --j) order[j] = order[j - 1];
          order[j] = k;
        }
        for (uint32_t i = count - 1; i > 0; --i) {
          stack_ref[sp] = n.child[order[i]];
          stack_entry[sp] = entries[order[i]];
          ++sp;
        }
        ref = n.child[order[0]];
        continue;
      }
    }
    // Next deferred reference whose entry is still not beyond the best hit.
    if (!pop_nearer(stack_ref, stack_entry, &sp, hit.t, &ref)) break;
  }
  return hit;
}

template <typename WideRay, uint32_t Features, typename P>
inline Hit<float> wide_closest(const SceneView& scene, const typename WideRay::Node* nodes,
                               const uint32_t* prims, const Ray<float>& ray, float t_max) {
  return wide_closest_from<WideRay, Features, P>(scene, nodes, prims, ray, t_max, 0,
                                                 {t_max, kNoPrimitive});
}

// Any hit before t_max: stops at the first. Leaf children are tested as soon as their box is
// hit; of the interior children, the nearest next, the others deferred. From the subtree of
// reference `start` (0 for a whole query), as wide_closest_from.
template <typename WideRay, uint32_t Features, typename P>
inline bool wide_occluded_from(const SceneView& scene, const typename WideRay::Node* nodes,
                               const uint32_t* prims, const Ray<float>& ray, float t_max,
                               uint32_t start) {
  constexpr uint32_t W = WideRay::Node::kWidth;
  WideRay box_ray(ray);
  box_ray.set_limit(t_max);
  uint32_t stack[kBvhWideStackSize<W>];
  uint32_t sp = 0;
  uint32_t ref = start;
  alignas(32) float entries[W];
  const auto leaf_occludes = [&](uint32_t leaf) {
    const uint32_t first = bvh4_leaf_first(leaf), end = first + bvh4_leaf_count(leaf);
    for (uint32_t k = first; k < end; ++k) {
      float t;
      if (BvhAccelT<Features>::template test_primitive<P, Query::Shadow>(scene, ray, prims[k],
                                                                         t_max, &t))
        return true;
    }
    return false;
  };
  for (;;) {
    if (bvh4_is_leaf(ref)) {
      if (leaf_occludes(ref)) return true;
    } else {
      // The box ray's lanes are read from memory at each node (an empty asm that may have
      // changed them): held in registers instead, they are spilled and reloaded around every
      // node's leaf tests, which need the vector registers for the scalar sphere test.
      asm("" : "+m"(box_ray));
      const typename WideRay::Node& n = nodes[ref];
      uint32_t mask = box_ray.hits(n, entries);
      if (mask != 0) {
        // Leaf children tested at once (an occluder ends the query), after the interior ones
        // are sorted: the nearest interior child next, the others deferred. Testing the leaves
        // together, not as the mask loop meets them, makes their scalar tests spill the
        // traversal's vector registers once a node rather than once a leaf.
        uint32_t next = ~0u;
        float next_entry = 0;
        uint32_t leaves[W];
        uint32_t leaf_count = 0;
        for (; mask != 0; mask &= mask - 1) {
          const uint32_t k = uint32_t(__builtin_ctz(mask));
          const uint32_t c = n.child[k];
          if (bvh4_is_leaf(c)) {
            leaves[leaf_count++] = c;
          } else if (next == ~0u) {
            next = c;
            next_entry = entries[k];
          } else if (entries[k] < next_entry) {
            stack[sp++] = next;
            next = c;
            next_entry = entries[k];
          } else {
            stack[sp++] = c;
          }
        }
        for (uint32_t j = 0; j < leaf_count; ++j)
          if (leaf_occludes(leaves[j])) return true;
        if (next != ~0u) {
          ref = next;
          continue;
        }
      }
    }
    if (sp == 0) break;
    ref = stack[--sp];
  }
  return false;
}

template <typename WideRay, uint32_t Features, typename P>
inline bool wide_occluded(const SceneView& scene, const typename WideRay::Node* nodes,
                          const uint32_t* prims, const Ray<float>& ray, float t_max) {
  return wide_occluded_from<WideRay, Features, P>(scene, nodes, prims, ray, t_max, 0);
}

// AVX2 from here to the pop: only what is defined here is compiled for it. The tracer's own
// functions (defined above, in other headers) stay SSE2 wherever they are not inlined here.
#pragma GCC push_options
#pragma GCC target("avx2")

// The end of BvhRay<float>::hits for eight slab intervals [*tn, tf] at once: each widened by
// kBvhMargin of its larger bound (the slab products' rounding), then accepted where it is not
// empty and meets [0, t_limit]. *tn becomes the widened entry t; bit i of the result is lane i's
// acceptance. Shared by the single-ray node test (Bvh8Ray) and the packet's (bvh8_packet.h), so
// both keep the scalar test's rule.
inline uint32_t widened_slab_accepts(__m256* tn, __m256 tf, __m256 t_limit) {
  const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  const __m256 m =
      _mm256_mul_ps(_mm256_set1_ps(kBvhMargin),
                    _mm256_max_ps(_mm256_and_ps(*tn, abs_mask), _mm256_and_ps(tf, abs_mask)));
  *tn = _mm256_sub_ps(*tn, m);
  tf = _mm256_add_ps(tf, m);
  const __m256 reject =
      _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(*tn, tf, _CMP_GT_OQ),
                                _mm256_cmp_ps(tf, _mm256_setzero_ps(), _CMP_LT_OQ)),
                   _mm256_cmp_ps(*tn, t_limit, _CMP_GT_OQ));
  return ~uint32_t(_mm256_movemask_ps(reject)) & 0xffu;
}

// Bvh4Ray's test with eight lanes: the same operations, lane by lane (VMAXPS/VMINPS are
// MAXPS/MINPS's a > b ? a : b and a < b ? a : b; the ordered quiet comparisons are CMPPS's).
struct Bvh8Ray {
  using Node = Bvh8Node;
  __m256 origin[3];
  __m256 inv_dir[3];
  uint32_t near_plane[3];
  uint32_t far_plane[3];

  explicit Bvh8Ray(const Ray<float>& ray) {
    const BvhRay<float> r(ray);
    const float o[3] = {r.origin.x, r.origin.y, r.origin.z};
    const float inv[3] = {r.inv_dir.x, r.inv_dir.y, r.inv_dir.z};
    for (uint32_t a = 0; a < 3; ++a) {
      origin[a] = _mm256_set1_ps(o[a]);
      inv_dir[a] = _mm256_set1_ps(inv[a]);
      near_plane[a] = 2 * a + (inv[a] < 0.0f ? 1 : 0);
      far_plane[a] = 2 * a + (inv[a] < 0.0f ? 0 : 1);
    }
  }

  __m256 t_limit = _mm256_set1_ps(0.0f);
  void set_limit(float t) { t_limit = _mm256_set1_ps(t); }
  uint32_t hits(const Bvh8Node& n, float t, float* entries) {
    set_limit(t);
    return hits(n, entries);
  }
  uint32_t hits(const Bvh8Node& n, float* entries) const {
    const auto slab = [&](uint32_t plane, uint32_t a) {
      return _mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(n.bounds[plane]), origin[a]), inv_dir[a]);
    };
    const __m256 tn_x = slab(near_plane[0], 0), tf_x = slab(far_plane[0], 0);
    const __m256 tn_y = slab(near_plane[1], 1), tf_y = slab(far_plane[1], 1);
    const __m256 tn_z = slab(near_plane[2], 2), tf_z = slab(far_plane[2], 2);
    __m256 tn = _mm256_max_ps(tn_z, _mm256_max_ps(tn_y, tn_x));
    const __m256 tf = _mm256_min_ps(tf_z, _mm256_min_ps(tf_y, tf_x));
    const uint32_t accepted = widened_slab_accepts(&tn, tf, t_limit);
    _mm256_store_ps(entries, tn);
    return accepted & n.mask;
  }
};

// The 8-wide traversals, everything they call inlined into them (flatten) so the box tests
// are AVX2; called, not inlined, from the SSE2 tracer.
template <uint32_t Features, typename P>
__attribute__((flatten, noinline)) Hit<float> closest8(const SceneView& scene, const Bvh4View& bvh,
                                                       const Ray<float>& ray, float t_max) {
  return wide_closest<Bvh8Ray, Features, P>(scene, bvh.nodes8, bvh.prims, ray, t_max);
}
template <uint32_t Features, typename P>
__attribute__((flatten, noinline)) bool occluded8(const SceneView& scene, const Bvh4View& bvh,
                                                  const Ray<float>& ray, float t_max) {
  return wide_occluded<Bvh8Ray, Features, P>(scene, bvh.nodes8, bvh.prims, ray, t_max);
}

#pragma GCC pop_options

// Features: as BvhAccelT's (bvh.h): without triangles the triangle test is not compiled in.
// Falls back to brute force while no tree is attached (SceneView::host_accel null, or an empty
// tree), as BvhAccel does without nodes.
template <uint32_t Features = kAllFeatures>
struct Bvh4AccelT {
  static const Bvh4View* tree(const SceneView& scene) {
    const Bvh4View* v = static_cast<const Bvh4View*>(scene.host_accel);
    return v && v->node_count > 0 ? v : nullptr;
  }

  template <typename P>
  static Hit<float> closest(const SceneView& scene, const Ray<float>& ray, float t_max) {
    static_assert(std::is_same_v<typename P::Real, float>, "the wide BVHs trace float rays");
    const Bvh4View* bvh = tree(scene);
    if (!bvh) return BruteForce::closest<P>(scene, ray, t_max);
    if (bvh->nodes8) return closest8<Features, P>(scene, *bvh, ray, t_max);
    return wide_closest<Bvh4Ray, Features, P>(scene, bvh->nodes, bvh->prims, ray, t_max);
  }

  template <typename P>
  static bool occluded(const SceneView& scene, const Ray<float>& ray, float t_max) {
    static_assert(std::is_same_v<typename P::Real, float>, "the wide BVHs trace float rays");
    const Bvh4View* bvh = tree(scene);
    if (!bvh) return BruteForce::occluded<P>(scene, ray, t_max);
    if (bvh->nodes8) return occluded8<Features, P>(scene, *bvh, ray, t_max);
    return wide_occluded<Bvh4Ray, Features, P>(scene, bvh->nodes, bvh->prims, ray, t_max);
  }
};

using Bvh4Accel = Bvh4AccelT<>;

}  // namespace raylab
