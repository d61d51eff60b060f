// The beam of a ray packet (ray_packet.h): per axis the range of its live lanes' origins and of
// their inverse directions, and one AVX2 test of a node's eight child boxes against all of them
// at once (interval arithmetic, as Boulos, Wald et al.'s culling of whole packets), where the
// per-lane test (bvh8_packet.h) takes one AVX2 test a child. It is conservative for every lane:
// it rejects a child only where each lane's own BvhRay<float>::hits rejects it, so a traversal
// that descends by it and tests each leaf box lane by lane still reaches every leaf each lane's
// single-ray traversal reaches.
//
// Why: float rounding is monotone (a <= b gives fl(a op c) <= fl(b op c), and the reverse for
// the subtrahend), so a lane's slab t, fl(fl(b - o) inv), lies between the float products of the
// range's ends (for inverse directions of one sign on the axis, a product of two intervals is
// bounded by its corners); min and max of such bounds bound min and max of the lanes' ts; the
// lane's widening kBvhMargin max(|tn|, |tf|) is at most the same of the bounds' largest
// magnitude; and the lane rejects a box when tn > tf, tf < 0 or tn > t_max, which the bounds'
// widened entry above their widened exit, their exit below zero, or their entry above the
// largest t_max imply for every lane. Any NaN in the bounds (inf - inf) fails every comparison:
// the child is accepted, as the scalar test accepts a NaN.
#pragma once

#include <immintrin.h>

#include <cstdint>

#include "renderers/core/bvh.h"
#include "renderers/core/bvh_wide_node.h"
#include "renderers/cpu/ray_packet.h"

#pragma GCC push_options
#pragma GCC target("avx2")

namespace raylab {

// The smallest and the largest of v's lanes, in every lane.
inline __m256 lanes_min(__m256 v) {
  v = _mm256_min_ps(v, _mm256_permute2f128_ps(v, v, 1));
  v = _mm256_min_ps(v, _mm256_shuffle_ps(v, v, _MM_SHUFFLE(1, 0, 3, 2)));
  return _mm256_min_ps(v, _mm256_shuffle_ps(v, v, _MM_SHUFFLE(2, 3, 0, 1)));
}
inline __m256 lanes_max(__m256 v) {
  v = _mm256_max_ps(v, _mm256_permute2f128_ps(v, v, 1));
  v = _mm256_max_ps(v, _mm256_shuffle_ps(v, v, _MM_SHUFFLE(1, 0, 3, 2)));
  return _mm256_max_ps(v, _mm256_shuffle_ps(v, v, _MM_SHUFFLE(2, 3, 0, 1)));
}

struct PacketBeam {
  // Per axis, the origin that gives each plane's smallest t (for_low) and its largest
  // (for_high): the largest origin and the smallest where the inverse directions are positive,
  // the other way round where they are negative. And the inverse directions' range.
  __m256 origin_for_low[3], origin_for_high[3];
  __m256 inv_lo[3], inv_hi[3];
  __m256 t_limit;  // the largest t_max of the live lanes
  bool common_origin = true;

  // False (and the beam unusable) where on some axis the lanes' inverse directions differ in
  // sign: their range would span both infinities. The lanes outside `lanes` must be copies of
  // live ones (complete_packet).
  bool set(const RayPacket8& pk) {
    const __m256 zero = _mm256_setzero_ps();
    for (uint32_t a = 0; a < 3; ++a) {
      const __m256 inv = _mm256_load_ps(pk.inv_dir[a]);
      const int negative = _mm256_movemask_ps(_mm256_cmp_ps(inv, zero, _CMP_LT_OQ));
      if (negative != 0 && negative != 0xff) return false;
      const __m256 o = _mm256_load_ps(pk.origin[a]);
      const __m256 o_lo = lanes_min(o), o_hi = lanes_max(o);
      common_origin &= _mm256_movemask_ps(_mm256_cmp_ps(o_lo, o_hi, _CMP_EQ_OQ)) == 0xff;
      origin_for_low[a] = negative ? o_lo : o_hi;
      origin_for_high[a] = negative ? o_hi : o_lo;
      inv_lo[a] = lanes_min(inv);
      inv_hi[a] = lanes_max(inv);
    }
    t_limit = lanes_max(_mm256_load_ps(pk.t_max));
    return true;
  }
  void set_limit(__m256 limit) { t_limit = limit; }

  // Bit k where child k of n may be hit by some lane; entry[k] a lower bound of every lane's
  // widened entry t into it (for ordering and for culling against the lanes' best hits).
  template <bool kCommonOrigin>
  uint32_t hits(const Bvh8Node& n, __m256* entry) const {
    __m256 tn_lo, tn_hi, tf_lo, tf_hi;
    for (uint32_t a = 0; a < 3; ++a) {
      // Each plane's range of lane ts [low, high].
      __m256 low[2], high[2];
      for (uint32_t side = 0; side < 2; ++side) {
        const __m256 b = _mm256_load_ps(n.bounds[2 * a + side]);
        const __m256 d_low = _mm256_sub_ps(b, origin_for_low[a]);
        const __m256 d_high = kCommonOrigin ? d_low : _mm256_sub_ps(b, origin_for_high[a]);
        low[side] = _mm256_min_ps(_mm256_mul_ps(d_low, inv_lo[a]), _mm256_mul_ps(d_low, inv_hi[a]));
        high[side] =
            _mm256_max_ps(_mm256_mul_ps(d_high, inv_lo[a]), _mm256_mul_ps(d_high, inv_hi[a]));
      }
      // A lane's near t on the axis is the min of its two planes' ts, its far t the max.
      const __m256 n_lo = _mm256_min_ps(low[0], low[1]), n_hi = _mm256_min_ps(high[0], high[1]);
      const __m256 f_lo = _mm256_max_ps(low[0], low[1]), f_hi = _mm256_max_ps(high[0], high[1]);
      if (a == 0) {
        tn_lo = n_lo, tn_hi = n_hi, tf_lo = f_lo, tf_hi = f_hi;
      } else {
        tn_lo = _mm256_max_ps(n_lo, tn_lo);
        tn_hi = _mm256_max_ps(n_hi, tn_hi);
        tf_lo = _mm256_min_ps(f_lo, tf_lo);
        tf_hi = _mm256_min_ps(f_hi, tf_hi);
      }
    }
    const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
    const __m256 largest = _mm256_max_ps(
        _mm256_max_ps(_mm256_and_ps(tn_lo, abs_mask), _mm256_and_ps(tn_hi, abs_mask)),
        _mm256_max_ps(_mm256_and_ps(tf_lo, abs_mask), _mm256_and_ps(tf_hi, abs_mask)));
    const __m256 m = _mm256_mul_ps(_mm256_set1_ps(kBvhMargin), largest);
    const __m256 tn = _mm256_sub_ps(tn_lo, m), tf = _mm256_add_ps(tf_hi, m);
    const __m256 reject =
        _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(tn, tf, _CMP_GT_OQ),
                                  _mm256_cmp_ps(tf, _mm256_setzero_ps(), _CMP_LT_OQ)),
                     _mm256_cmp_ps(tn, t_limit, _CMP_GT_OQ));
    *entry = tn;
    return ~uint32_t(_mm256_movemask_ps(reject)) & n.mask;
  }
};

}  // namespace raylab

#pragma GCC pop_options
