// Packets of up to eight rays traced together over the 8-wide tree (AVX2): the tree is walked
// once for the packet, each node's children tested against all its live lanes at once (one
// AVX2 box test a child, a lane a ray), each leaf's spheres likewise (sphere_packet.h), with a
// mask of live lanes that narrows on the way down. The shadow query drops a lane as soon as it
// is occluded (any hit: its early exit) and ends when none is left. Where a subtree is entered
// by few lanes the packet has lost its coherence, and those lanes finish it one ray at a time
// (Benthin, Wald, Woop, Ernst and Mark 2012's hybrid; the single-ray traversal is bvh4.h's).
//
// The exactness contract of bvh.h holds lane by lane, so each lane's answer is the single-ray
// query's, which is BruteForce's: each lane's box test is BvhRay<float>::hits's operations on the
// binary tree's own boxes (min/max of the two slab ts is first_slab's and next_slab's
// comparisons), its primitive tests are BvhAccelT's (the sphere's in SIMD, bit for bit), and the
// closest query keeps per lane the rules of wide_closest: t below the float after the best t, an
// equal t to the lower primitive id, a deferred subtree dropped for a lane only where that lane's
// entry is beyond its best hit. The order of visits differs from the single ray's, which neither
// answer depends on. tests/unit/bvh8_packet_test.cpp holds every lane to the single-ray query.
#pragma once

#include <immintrin.h>

#include <cstdint>

#include "renderers/cpu/bvh4.h"
#include "renderers/cpu/packet_beam.h"
#include "renderers/cpu/ray_packet.h"
#include "renderers/cpu/sphere_packet.h"

namespace raylab {

// A subtree entered by this many live lanes or fewer is finished one ray at a time
// (docs/fast-variants.md measures the choice).
constexpr uint32_t kPacketSingleRayLanes = 2;
// The same for the beam traversal, whose node test costs the same for any number of lanes.
constexpr uint32_t kBeamSingleRayLanes = 0;

#pragma GCC push_options
#pragma GCC target("avx2")

// The packet made ready for the traversal (ray_packet.h): the lanes outside `lanes` (not empty)
// copies of its first lane, and every lane's inverse direction, BvhRay<float>::safe_inverse's
// operations: 1 / d where that is at most 1e30 in magnitude, else -1e30 for d < 0, 1e30
// otherwise (a zero or a NaN).
inline void complete_packet(RayPacket8& pk, uint32_t lanes) {
  if (lanes != kAllPacketLanes) {
    const uint32_t first = uint32_t(__builtin_ctz(lanes));
    const __m256i live =
        _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(int(lanes)),
                                            _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128)),
                           _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128));
    const auto fill = [&](float* row) {
      const __m256 v = _mm256_load_ps(row);
      _mm256_store_ps(row,
                      _mm256_blendv_ps(_mm256_set1_ps(row[first]), v, _mm256_castsi256_ps(live)));
    };
    for (uint32_t a = 0; a < 3; ++a) {
      fill(pk.origin[a]);
      fill(pk.dir[a]);
    }
    fill(pk.t_max);
    fill(reinterpret_cast<float*>(pk.origin_prim));
    fill(reinterpret_cast<float*>(pk.origin_inside));
  }
  const __m256 big = _mm256_set1_ps(1e30f);
  const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  for (uint32_t a = 0; a < 3; ++a) {
    const __m256 d = _mm256_load_ps(pk.dir[a]);
    const __m256 inv = _mm256_div_ps(_mm256_set1_ps(1.0f), d);
    const __m256 clamped = _mm256_blendv_ps(big, _mm256_xor_ps(big, _mm256_set1_ps(-0.0f)),
                                            _mm256_cmp_ps(d, _mm256_setzero_ps(), _CMP_LT_OQ));
    const __m256 small = _mm256_cmp_ps(_mm256_and_ps(inv, abs_mask), big, _CMP_LE_OQ);
    _mm256_store_ps(pk.inv_dir[a], _mm256_blendv_ps(clamped, inv, small));
  }
}

// Child k of node n against the packet's lanes: bit i set when lane i's widened slab interval
// meets [0, t_limit_i], BvhRay<float>::hits's very operations; each lane's entry t into *entry.
inline uint32_t packet_box_hits(const Bvh8Node& n, uint32_t k, const RayPacket8& pk, __m256 t_limit,
                                __m256* entry) {
  const auto slab = [&](uint32_t axis, __m256* near, __m256* far) {
    const __m256 o = _mm256_load_ps(pk.origin[axis]), inv = _mm256_load_ps(pk.inv_dir[axis]);
    const __m256 t0 = _mm256_mul_ps(_mm256_sub_ps(_mm256_set1_ps(n.bounds[2 * axis][k]), o), inv);
    const __m256 t1 =
        _mm256_mul_ps(_mm256_sub_ps(_mm256_set1_ps(n.bounds[2 * axis + 1][k]), o), inv);
    *near = _mm256_min_ps(t0, t1);  // t0 < t1 ? t0 : t1
    *far = _mm256_max_ps(t1, t0);   // t0 < t1 ? t1 : t0
  };
  __m256 tn, tf, near, far;
  slab(0, &tn, &tf);
  slab(1, &near, &far);
  tn = _mm256_max_ps(near, tn);  // near > tn ? near : tn
  tf = _mm256_min_ps(far, tf);   // far < tf ? far : tf
  slab(2, &near, &far);
  tn = _mm256_max_ps(near, tn);
  tf = _mm256_min_ps(far, tf);
  const uint32_t accepted = widened_slab_accepts(&tn, tf, t_limit);
  *entry = tn;
  return accepted & kAllPacketLanes;
}

// The lanes of `lanes` a leaf child k of n, accepted by the beam, is tested for. With triangles,
// those whose own box test lets them in: a triangle is tested lane by lane. Spheres alone: all of
// them, as the SIMD sphere test costs about the box test and leaves hold 1.2 spheres on average
// in the paper's tree (the box test let 80% of the lanes through there).
template <uint32_t Features>
inline uint32_t leaf_lanes(const Bvh8Node& n, uint32_t k, const RayPacket8& pk, __m256 t_limit,
                           uint32_t lanes) {
  if constexpr (!has_feature(Features, kFeatureTriangles)) {
    return lanes;
  } else {
    __m256 entry;
    return packet_box_hits(n, k, pk, t_limit, &entry) & lanes;
  }
}

// The lanes whose ray leaves primitive `prim`: bit i where origin_prim[i] == prim.
inline uint32_t packet_lanes_leaving(const RayPacket8& pk, uint32_t prim) {
  const __m256i own =
      _mm256_cmpeq_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(pk.origin_prim)),
                         _mm256_set1_epi32(int(prim)));
  return uint32_t(_mm256_movemask_ps(_mm256_castsi256_ps(own)));
}
inline uint32_t packet_lanes_inside(const RayPacket8& pk) {
  const __m256i in =
      _mm256_cmpgt_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(pk.origin_inside)),
                         _mm256_setzero_si256());
  return uint32_t(_mm256_movemask_ps(_mm256_castsi256_ps(in)));
}

// Primitive `prim` against the lanes of `lanes` with BvhAccelT::test_primitive's rules: the
// lanes that hit it at t in (0, t_max), t in t_out. Spheres in SIMD; a triangle lane by lane.
template <uint32_t Features, Query Q>
inline uint32_t packet_primitive_hits(const SceneView& scene, const RayPacket8& pk, uint32_t prim,
                                      uint32_t lanes, uint32_t inside, __m256 t_max,
                                      __m256* t_out) {
  const uint32_t own = packet_lanes_leaving(pk, prim) & lanes;
  if (!has_feature(Features, kFeatureTriangles) || prim < scene.sphere_count) {
    // The sphere a ray leaves outwards is skipped; the one it leaves inwards counts with its far
    // root only.
    const uint32_t live = lanes & ~(own & ~inside);
    if (live == 0) return 0;
    return sphere_packet_hits<Q>(scene.spheres[prim], pk, live, own & inside, t_max, t_out);
  }
  const uint32_t live = lanes & ~own;  // the triangle a ray leaves is skipped
  alignas(32) float limits[kPacketWidth], ts[kPacketWidth] = {};
  _mm256_store_ps(limits, t_max);
  uint32_t hits = 0;
  const Vec3u tri = scene.triangles[prim - scene.sphere_count];
  for (uint32_t m = live; m != 0; m &= m - 1) {
    const uint32_t lane = uint32_t(__builtin_ctz(m));
    if (intersect_triangle<Fp32, Q>(scene.vertices[tri.x], scene.vertices[tri.y],
                                    scene.vertices[tri.z], pk.ray(lane), limits[lane], &ts[lane]))
      hits |= 1u << lane;
  }
  *t_out = _mm256_load_ps(ts);
  return hits;
}

// The lanes of `lanes` occluded before their t_max, the tree walked by the packet's beam
// (packet_beam.h): one test of a node's children for the whole packet, then each leaf child's
// box lane by lane (packet_box_hits) and its spheres for the lanes in it. `pk` is complete.
template <uint32_t Features, typename P, bool kCommonOrigin>
inline uint32_t occluded8_beam(const SceneView& scene, const Bvh4View& bvh, const RayPacket8& pk,
                               uint32_t lanes, const PacketBeam& beam) {
  const Bvh8Node* nodes = bvh.nodes8;
  const uint32_t* prims = bvh.prims;
  const __m256 t_max = _mm256_load_ps(pk.t_max);
  const uint32_t inside = packet_lanes_inside(pk);
  uint32_t stack[kBvhWideStackSize<8>];
  uint32_t sp = 0;
  uint32_t live = lanes;  // not yet occluded
  uint32_t ref = 0;       // the root, interior
  for (;;) {
    if (uint32_t(__builtin_popcount(live)) <= kBeamSingleRayLanes) {
      // Too few lanes left for the beam to pay: each finishes this subtree and the deferred ones
      // alone.
      for (uint32_t m = live; m != 0; m &= m - 1) {
        const uint32_t lane = uint32_t(__builtin_ctz(m));
        const Ray<float> ray = pk.ray(lane);
        bool blocked =
            wide_occluded_from<Bvh8Ray, Features, P>(scene, nodes, prims, ray, pk.t_max[lane], ref);
        for (uint32_t i = sp; i > 0 && !blocked; --i)
          blocked = wide_occluded_from<Bvh8Ray, Features, P>(scene, nodes, prims, ray,
                                                             pk.t_max[lane], stack[i - 1]);
        if (blocked) live &= ~(1u << lane);
      }
      break;
    }
    const Bvh8Node& n = nodes[ref];
    __m256 entry_v;
    uint32_t in = beam.hits<kCommonOrigin>(n, &entry_v);
    if (in != 0) {
      alignas(32) float entry[8];
      _mm256_store_ps(entry, entry_v);
      uint32_t next = ~0u;
      float next_entry = 0;
      for (; in != 0; in &= in - 1) {
        const uint32_t k = uint32_t(__builtin_ctz(in));
        const uint32_t c = n.child[k];
        if (bvh4_is_leaf(c)) {
          uint32_t m = leaf_lanes<Features>(n, k, pk, t_max, live);
          const uint32_t first = bvh4_leaf_first(c), end = first + bvh4_leaf_count(c);
          for (uint32_t i = first; i < end && (m &= live) != 0; ++i) {
            __m256 t;
            live &= ~packet_primitive_hits<Features, Query::Shadow>(scene, pk, prims[i], m, inside,
                                                                    t_max, &t);
          }
          if (live == 0) return lanes;
        } else if (next == ~0u) {
          next = c, next_entry = entry[k];
        } else if (entry[k] < next_entry) {
          stack[sp++] = next;
          next = c, next_entry = entry[k];
        } else {
          stack[sp++] = c;
        }
      }
      if (next != ~0u) {
        ref = next;
        continue;
      }
    }
    if (sp == 0) break;
    ref = stack[--sp];
  }
  return lanes & ~live;
}

// The lanes of `lanes` occluded before their t_max (bit i: lane i's shadow ray is blocked). The
// live lanes of `pk` are set; the rest of it is completed here.
template <uint32_t Features, typename P>
__attribute__((flatten, noinline)) uint32_t occluded8_packet(const SceneView& scene,
                                                             const Bvh4View& bvh, RayPacket8& pk,
                                                             uint32_t lanes) {
  complete_packet(pk, lanes);
  PacketBeam beam;
  if (beam.set(pk)) {
    return beam.common_origin ? occluded8_beam<Features, P, true>(scene, bvh, pk, lanes, beam)
                              : occluded8_beam<Features, P, false>(scene, bvh, pk, lanes, beam);
  }
  const Bvh8Node* nodes = bvh.nodes8;
  const uint32_t* prims = bvh.prims;
  const __m256 t_max = _mm256_load_ps(pk.t_max);
  const uint32_t inside = packet_lanes_inside(pk);
  struct Deferred {
    uint32_t ref, lanes;
  };
  Deferred stack[kBvhWideStackSize<8>];
  uint32_t sp = 0;
  uint32_t live = lanes;  // not yet occluded
  uint32_t ref = 0, mask = lanes;
  // The leaf's primitives against the lanes of `m`; clears the occluded ones from `live`.
  const auto leaf = [&](uint32_t leaf_ref, uint32_t m) {
    const uint32_t first = bvh4_leaf_first(leaf_ref), end = first + bvh4_leaf_count(leaf_ref);
    for (uint32_t k = first; k < end && (m &= live) != 0; ++k) {
      __m256 t;
      live &= ~packet_primitive_hits<Features, Query::Shadow>(scene, pk, prims[k], m, inside, t_max,
                                                              &t);
    }
  };
  for (;;) {
    mask &= live;
    if (mask != 0) {
      if (uint32_t(__builtin_popcount(mask)) <= kPacketSingleRayLanes) {
        for (uint32_t m = mask; m != 0; m &= m - 1) {
          const uint32_t lane = uint32_t(__builtin_ctz(m));
          if (wide_occluded_from<Bvh8Ray, Features, P>(scene, nodes, prims, pk.ray(lane),
                                                       pk.t_max[lane], ref))
            live &= ~(1u << lane);
        }
      } else if (bvh4_is_leaf(ref)) {
        leaf(ref, mask);
      } else {
        // Leaf children tested at once, after the interior ones are sorted: the nearest (by the
        // entry of its first lane) next, the others deferred with the lanes that entered them.
        const Bvh8Node& n = nodes[ref];
        uint32_t next = ~0u, next_lanes = 0;
        float next_entry = 0;
        Deferred leaves[8];
        uint32_t leaf_count = 0;
        alignas(32) float entries[kPacketWidth];
        for (uint32_t slots = n.mask; slots != 0; slots &= slots - 1) {
          const uint32_t k = uint32_t(__builtin_ctz(slots));
          __m256 entry;
          const uint32_t in = packet_box_hits(n, k, pk, t_max, &entry) & mask;
          if (in == 0) continue;
          const uint32_t c = n.child[k];
          if (bvh4_is_leaf(c)) {
            leaves[leaf_count++] = {c, in};
            continue;
          }
          _mm256_store_ps(entries, entry);
          const float e = entries[__builtin_ctz(in)];
          if (next == ~0u) {
            next = c, next_lanes = in, next_entry = e;
          } else if (e < next_entry) {
            stack[sp++] = {next, next_lanes};
            next = c, next_lanes = in, next_entry = e;
          } else {
            stack[sp++] = {c, in};
          }
        }
        for (uint32_t j = 0; j < leaf_count && live != 0; ++j) leaf(leaves[j].ref, leaves[j].lanes);
        if (live == 0) break;
        if (next != ~0u) {
          ref = next;
          mask = next_lanes;
          continue;
        }
      }
      if (live == 0) break;
    }
    if (sp == 0) break;
    --sp;
    ref = stack[sp].ref;
    mask = stack[sp].lanes;
  }
  return lanes & ~live;
}

// Each lane's closest hit before its t_max, the tree walked by the packet's beam
// (packet_beam.h): one test of a node's children for the whole packet, culled against the
// largest best t of the live lanes, then each leaf child's box lane by lane against the lane's
// own best t, and its spheres for the lanes in it, with wide_closest's rules per lane. Children
// near first by the beam's entry bound; a deferred one dropped once that bound is beyond every
// lane's best t. `pk` is complete.
template <uint32_t Features, typename P, bool kCommonOrigin>
inline void closest8_beam(const SceneView& scene, const Bvh4View& bvh, const RayPacket8& pk,
                          uint32_t lanes, PacketBeam& beam, Hit<float>* hits) {
  const Bvh8Node* nodes = bvh.nodes8;
  const uint32_t* prims = bvh.prims;
  const uint32_t inside = packet_lanes_inside(pk);
  const __m256i lane_bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
  const __m256 live = _mm256_castsi256_ps(
      _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(int(lanes)), lane_bits), lane_bits));
  const __m256 minus_inf = _mm256_set1_ps(-INFINITY);
  alignas(32) float best_t[kPacketWidth], limit[kPacketWidth];
  uint32_t best_prim[kPacketWidth];
  for (uint32_t i = 0; i < kPacketWidth; ++i) {
    best_t[i] = limit[i] = pk.t_max[i];
    best_prim[i] = kNoPrimitive;
  }
  beam.set_limit(lanes_max(_mm256_blendv_ps(minus_inf, _mm256_load_ps(best_t), live)));
  struct Deferred {
    uint32_t ref, lanes;  // a leaf's: the lanes its box let in
    float entry;
  };
  Deferred stack[kBvhWideStackSize<8>];
  uint32_t sp = 0;
  Deferred cur{0, lanes, 0.0f};  // the root, interior
  for (;;) {
    if (bvh4_is_leaf(cur.ref)) {
      const uint32_t first = bvh4_leaf_first(cur.ref), end = first + bvh4_leaf_count(cur.ref);
      bool better = false;
      for (uint32_t k = first; k < end; ++k) {
        const uint32_t prim = prims[k];
        __m256 t_v;
        uint32_t hit = packet_primitive_hits<Features, Query::Closest>(
            scene, pk, prim, cur.lanes, inside, _mm256_load_ps(limit), &t_v);
        if (hit == 0) continue;
        alignas(32) float t[kPacketWidth];
        _mm256_store_ps(t, t_v);
        for (; hit != 0; hit &= hit - 1) {
          const uint32_t lane = uint32_t(__builtin_ctz(hit));
          if (t[lane] < best_t[lane] || (t[lane] == best_t[lane] && prim < best_prim[lane])) {
            best_t[lane] = t[lane];
            best_prim[lane] = prim;
            limit[lane] = bvh_next_up(t[lane]);
            better = true;
          }
        }
      }
      if (better)
        beam.set_limit(lanes_max(_mm256_blendv_ps(minus_inf, _mm256_load_ps(best_t), live)));
    } else {
      const Bvh8Node& n = nodes[cur.ref];
      __m256 entry_v;
      uint32_t in = beam.hits<kCommonOrigin>(n, &entry_v);
      alignas(32) float entry[8];
      _mm256_store_ps(entry, entry_v);
      Deferred child[8];
      uint32_t order[8];
      uint32_t count = 0;
      const __m256 box_limit = _mm256_load_ps(best_t);
      for (; in != 0; in &= in - 1) {
        const uint32_t k = uint32_t(__builtin_ctz(in));
        Deferred c{n.child[k], lanes, entry[k]};
        if (bvh4_is_leaf(c.ref)) {
          c.lanes = leaf_lanes<Features>(n, k, pk, box_limit, lanes);
          if (c.lanes == 0) continue;
        }
        child[count] = c;
        uint32_t j = count;
        for (; j > 0 && child[order[j - 1]].entry > c.entry; --j) order[j] = order[j - 1];
        order[j] = count;
        ++count;
      }
      if (count > 0) {
        for (uint32_t i = count - 1; i > 0; --i) stack[sp++] = child[order[i]];
        cur = child[order[0]];
        continue;
      }
    }
    // The next deferred subtree whose entry bound is not beyond every lane's best t.
    const float largest_best = _mm256_cvtss_f32(beam.t_limit);
    while (sp > 0 && !(stack[sp - 1].entry <= largest_best)) --sp;
    if (sp == 0) break;
    cur = stack[--sp];
  }
  for (uint32_t m = lanes; m != 0; m &= m - 1) {
    const uint32_t lane = uint32_t(__builtin_ctz(m));
    hits[lane] = {best_t[lane], best_prim[lane]};
  }
}

// Each lane's closest hit before its t_max, into hits[lane] (lanes of `lanes` only). The live
// lanes of `pk` are set; the rest of it is completed here.
template <uint32_t Features, typename P>
__attribute__((flatten, noinline)) void closest8_packet(const SceneView& scene, const Bvh4View& bvh,
                                                        RayPacket8& pk, uint32_t lanes,
                                                        Hit<float>* hits) {
  complete_packet(pk, lanes);
  PacketBeam beam;
  if (beam.set(pk)) {
    if (beam.common_origin)
      return closest8_beam<Features, P, true>(scene, bvh, pk, lanes, beam, hits);
    return closest8_beam<Features, P, false>(scene, bvh, pk, lanes, beam, hits);
  }
  const Bvh8Node* nodes = bvh.nodes8;
  const uint32_t* prims = bvh.prims;
  const uint32_t inside = packet_lanes_inside(pk);
  // Per lane as wide_closest: the best t (also the box test's limit) and the primitive test's
  // limit, t_max at first, then the float after the best t.
  alignas(32) float best_t[kPacketWidth], limit[kPacketWidth];
  uint32_t best_prim[kPacketWidth];
  for (uint32_t i = 0; i < kPacketWidth; ++i) {
    best_t[i] = limit[i] = pk.t_max[i];
    best_prim[i] = kNoPrimitive;
  }
  struct Deferred {
    uint32_t ref, lanes;
  };
  Deferred stack[kBvhWideStackSize<8>];
  alignas(32) float stack_entry[kBvhWideStackSize<8>][kPacketWidth];
  uint32_t sp = 0;
  uint32_t ref = 0, mask = lanes;
  for (;;) {
    if (mask != 0) {
      if (uint32_t(__builtin_popcount(mask)) <= kPacketSingleRayLanes) {
        for (uint32_t m = mask; m != 0; m &= m - 1) {
          const uint32_t lane = uint32_t(__builtin_ctz(m));
          const Hit<float> h = wide_closest_from<Bvh8Ray, Features, P>(
              scene, nodes, prims, pk.ray(lane), pk.t_max[lane], ref,
              {best_t[lane], best_prim[lane]});
          if (h.prim != best_prim[lane] || h.t != best_t[lane]) {
            best_t[lane] = h.t;
            best_prim[lane] = h.prim;
            limit[lane] = bvh_next_up(h.t);
          }
        }
      } else if (bvh4_is_leaf(ref)) {
        const uint32_t first = bvh4_leaf_first(ref), end = first + bvh4_leaf_count(ref);
        for (uint32_t k = first; k < end; ++k) {
          const uint32_t prim = prims[k];
          alignas(32) float ts[kPacketWidth];
          __m256 t;
          uint32_t hit = packet_primitive_hits<Features, Query::Closest>(
              scene, pk, prim, mask, inside, _mm256_load_ps(limit), &t);
          if (hit == 0) continue;
          _mm256_store_ps(ts, t);
          for (; hit != 0; hit &= hit - 1) {
            const uint32_t lane = uint32_t(__builtin_ctz(hit));
            if (ts[lane] < best_t[lane] || (ts[lane] == best_t[lane] && prim < best_prim[lane])) {
              best_t[lane] = ts[lane];
              best_prim[lane] = prim;
              limit[lane] = bvh_next_up(ts[lane]);
            }
          }
        }
      } else {
        // The children hit, near first by the entry of each one's first lane.
        const Bvh8Node& n = nodes[ref];
        const __m256 box_limit = _mm256_load_ps(best_t);
        uint32_t child_ref[8], child_lanes[8], order[8];
        float key[8];
        alignas(32) float child_entry[8][kPacketWidth];
        uint32_t count = 0;
        for (uint32_t slots = n.mask; slots != 0; slots &= slots - 1) {
          const uint32_t k = uint32_t(__builtin_ctz(slots));
          __m256 entry;
          const uint32_t in = packet_box_hits(n, k, pk, box_limit, &entry) & mask;
          if (in == 0) continue;
          _mm256_store_ps(child_entry[count], entry);
          child_ref[count] = n.child[k];
          child_lanes[count] = in;
          key[count] = child_entry[count][__builtin_ctz(in)];
          // Insertion by key.
          uint32_t j = count;
          for (; j > 0 && key[order[j - 1]] > key[count]; --j) order[j] = order[j - 1];
          order[j] = count;
          ++count;
        }
        if (count > 0) {
          for (uint32_t i = count - 1; i > 0; --i) {
            const uint32_t c = order[i];
            stack[sp] = {child_ref[c], child_lanes[c]};
            _mm256_store_ps(stack_entry[sp], _mm256_load_ps(child_entry[c]));
            ++sp;
          }
          ref = child_ref[order[0]];
          mask = child_lanes[order[0]];
          continue;
        }
      }
    }
    // The next deferred subtree, with the lanes whose entry is still not beyond their best hit.
    mask = 0;
    while (sp > 0 && mask == 0) {
      --sp;
      const __m256 nearer =
          _mm256_cmp_ps(_mm256_load_ps(stack_entry[sp]), _mm256_load_ps(best_t), _CMP_LE_OQ);
      mask = stack[sp].lanes & uint32_t(_mm256_movemask_ps(nearer));
      ref = stack[sp].ref;
    }
    if (mask == 0) break;
  }
  for (uint32_t m = lanes; m != 0; m &= m - 1) {
    const uint32_t lane = uint32_t(__builtin_ctz(m));
    hits[lane] = {best_t[lane], best_prim[lane]};
  }
}

#pragma GCC pop_options

// Bvh4AccelT with packet queries (the tracer's shadow batches, tracer.h, and the CPU renderer's
// tiles of camera rays, cpu_renderer.h): over the 8-wide tree as above; over the 4-wide one, or
// without a tree, one ray at a time.
template <uint32_t Features = kAllFeatures>
struct Bvh4PacketAccelT : Bvh4AccelT<Features> {
  using Single = Bvh4AccelT<Features>;
  static constexpr bool kShadowBatches = true;
  static constexpr bool kPacketTiles = true;

  // Packets where the tree is 8-wide (so the CPU has AVX2).
  static bool traces_packets(const SceneView& scene) {
    const Bvh4View* bvh = Single::tree(scene);
    return bvh && bvh->nodes8;
  }

  // A hit point's shadow rays (tracer.h, TracesShadowBatches): a packet from one origin for
  // each light's samples, whose beam is narrow (the paper's two area lights, 20 apart, seen
  // together from a point between them would need both signs of x); a light's run of
  // kPacketSingleRayLanes samples or fewer goes one ray at a time, as the packet's own subtrees
  // of so few lanes do.
  template <typename P, typename Sample>
  static uint32_t occluded_batch(const SceneView& scene, const Ray<float>& from,
                                 const Sample* samples, uint32_t count) {
    Ray<float> r = from;
    const Bvh4View* bvh = Single::tree(scene);
    uint32_t occluded = 0;
    for (uint32_t begin = 0, end = 0; begin < count; begin = end) {
      end = begin + 1;
      while (end < count && samples[end].light == samples[begin].light) ++end;
      if (!bvh || !bvh->nodes8 || end - begin <= kPacketSingleRayLanes) {
        for (uint32_t i = begin; i < end; ++i) {
          r.dir = samples[i].to_light;
          if (Single::template occluded<P>(scene, r, samples[i].dist)) occluded |= 1u << i;
        }
        continue;
      }
      RayPacket8 pk;
      for (uint32_t i = begin; i < end; ++i) {
        r.dir = samples[i].to_light;
        pk.set(i - begin, r, samples[i].dist);
      }
      occluded |= occluded8_packet<Features, P>(scene, *bvh, pk, (1u << (end - begin)) - 1)
                  << begin;
    }
    return occluded;
  }

  // The lanes of `lanes` whose ray is occluded before its t_max; a packet of
  // kPacketSingleRayLanes lanes or fewer one ray at a time.
  template <typename P>
  static uint32_t occluded_packet(const SceneView& scene, RayPacket8& pk, uint32_t lanes) {
    const Bvh4View* bvh = Single::tree(scene);
    if (bvh && bvh->nodes8 && uint32_t(__builtin_popcount(lanes)) > kPacketSingleRayLanes)
      return occluded8_packet<Features, P>(scene, *bvh, pk, lanes);
    uint32_t occluded = 0;
    for (uint32_t m = lanes; m != 0; m &= m - 1) {
      const uint32_t lane = uint32_t(__builtin_ctz(m));
      if (Single::template occluded<P>(scene, pk.ray(lane), pk.t_max[lane])) occluded |= 1u << lane;
    }
    return occluded;
  }

  template <typename P>
  static void closest_packet(const SceneView& scene, RayPacket8& pk, uint32_t lanes,
                             Hit<float>* hits) {
    const Bvh4View* bvh = Single::tree(scene);
    if (bvh && bvh->nodes8 && uint32_t(__builtin_popcount(lanes)) > kPacketSingleRayLanes)
      return closest8_packet<Features, P>(scene, *bvh, pk, lanes, hits);
    for (uint32_t m = lanes; m != 0; m &= m - 1) {
      const uint32_t lane = uint32_t(__builtin_ctz(m));
      hits[lane] = Single::template closest<P>(scene, pk.ray(lane), pk.t_max[lane]);
    }
  }
};

using Bvh4PacketAccel = Bvh4PacketAccelT<>;

}  // namespace raylab
