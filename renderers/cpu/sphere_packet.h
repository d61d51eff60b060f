// One sphere against the eight rays of a packet at once (AVX2): intersect_sphere<Fp32, Q>'s
// float operations (intersect.h), lane by lane, in the same order, so each lane gives that
// test's answer and t bit for bit. No FMA (the AVX2 target below has none: a fused multiply-add
// would round once where the scalar test rounds twice), and every comparison is the scalar
// one's, ordered or not as it is there, so a NaN goes the same way. The roots that pass the plain
// test and the quick acceptance are decided here; the few that need the full error bound (in
// the paper's frame 67 of 392 thousand roots) go to the scalar test itself, lane by lane.
#pragma once

#include <immintrin.h>

#include <cstdint>

#include "renderers/core/intersect.h"
#include "renderers/cpu/ray_packet.h"

#pragma GCC push_options
#pragma GCC target("avx2")

namespace raylab {

// The lanes of `lanes` whose ray meets `sphere` at t in (0, t_max) by intersect_sphere<Fp32, Q>'s
// rules, with that t in t_out's lane. far_only: the lanes whose ray leaves this sphere inwards
// (only its far root counts).
template <Query Q>
inline uint32_t sphere_packet_hits(const Vec4f& sphere, const RayPacket8& pk, uint32_t lanes,
                                   uint32_t far_only, __m256 t_max, __m256* t_out) {
  const __m256 zero = _mm256_setzero_ps();
  const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  const __m256 sign = _mm256_castsi256_ps(_mm256_set1_epi32(INT32_MIN));
  const __m256 radius = _mm256_set1_ps(sphere.w);
  // f = o - c; b = f.d; l = f - d b; disc = r^2 - l.l
  const __m256 fx = _mm256_sub_ps(_mm256_load_ps(pk.origin[0]), _mm256_set1_ps(sphere.x));
  const __m256 fy = _mm256_sub_ps(_mm256_load_ps(pk.origin[1]), _mm256_set1_ps(sphere.y));
  const __m256 fz = _mm256_sub_ps(_mm256_load_ps(pk.origin[2]), _mm256_set1_ps(sphere.z));
  const __m256 dx = _mm256_load_ps(pk.dir[0]), dy = _mm256_load_ps(pk.dir[1]),
               dz = _mm256_load_ps(pk.dir[2]);
  const __m256 b = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(fx, dx), _mm256_mul_ps(fy, dy)),
                                 _mm256_mul_ps(fz, dz));
  const __m256 lx = _mm256_sub_ps(fx, _mm256_mul_ps(dx, b));
  const __m256 ly = _mm256_sub_ps(fy, _mm256_mul_ps(dy, b));
  const __m256 lz = _mm256_sub_ps(fz, _mm256_mul_ps(dz, b));
  const __m256 rr = _mm256_mul_ps(radius, radius);
  const __m256 ll = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(lx, lx), _mm256_mul_ps(ly, ly)),
                                  _mm256_mul_ps(lz, lz));
  const __m256 disc = _mm256_sub_ps(rr, ll);
  // if (disc < 0) return false: kept where !(disc < 0), NaN included.
  uint32_t pass = lanes & uint32_t(_mm256_movemask_ps(_mm256_cmp_ps(disc, zero, _CMP_NLT_UQ)));
  if (pass == 0) return 0;
  const __m256 root = _mm256_sqrt_ps(disc);
  // q = b > 0 ? -(b + root) : (root - b); if (q == 0) return false
  const __m256 q =
      _mm256_blendv_ps(_mm256_sub_ps(root, b), _mm256_xor_ps(_mm256_add_ps(b, root), sign),
                       _mm256_cmp_ps(b, zero, _CMP_GT_OQ));
  pass &= uint32_t(_mm256_movemask_ps(_mm256_cmp_ps(q, zero, _CMP_NEQ_UQ)));
  const __m256 ff = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(fx, fx), _mm256_mul_ps(fy, fy)),
                                  _mm256_mul_ps(fz, fz));
  const __m256 c = _mm256_sub_ps(ff, rr);
  // t0 = c * (1 / q), t1 = q, swapped when t0 > t1.
  const __m256 c_over_q = _mm256_mul_ps(c, _mm256_div_ps(_mm256_set1_ps(1.0f), q));
  const __m256 swapped = _mm256_cmp_ps(c_over_q, q, _CMP_GT_OQ);
  const __m256 t0 = _mm256_blendv_ps(c_over_q, q, swapped);
  const __m256 t1 = _mm256_blendv_ps(q, c_over_q, swapped);
  // near = !far_only && t0 > 0; t = near ? t0 : t1; kept where t > 0 && t < t_max.
  const __m256i lane_bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
  const __m256 far_lanes = _mm256_castsi256_ps(
      _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(int(far_only)), lane_bits), lane_bits));
  const __m256 near = _mm256_andnot_ps(far_lanes, _mm256_cmp_ps(t0, zero, _CMP_GT_OQ));
  const __m256 t = _mm256_blendv_ps(t1, t0, near);
  pass &= uint32_t(_mm256_movemask_ps(
      _mm256_and_ps(_mm256_cmp_ps(t, zero, _CMP_GT_OQ), _mm256_cmp_ps(t, t_max, _CMP_LT_OQ))));
  if (pass == 0) return 0;
  // The quick acceptance: (near || swapped) && 16 |q| >= |f|_1 + |r| && |c| >= 64 g(6) (f.f + r^2)
  // (&& 1.0625 t < t_max for a shadow ray).
  const __m256 f1 =
      _mm256_add_ps(_mm256_add_ps(_mm256_and_ps(fx, abs_mask), _mm256_and_ps(fy, abs_mask)),
                    _mm256_and_ps(fz, abs_mask));
  const __m256 aq = _mm256_and_ps(q, abs_mask);
  __m256 quick = _mm256_or_ps(near, swapped);
  quick = _mm256_and_ps(
      quick, _mm256_cmp_ps(_mm256_mul_ps(aq, _mm256_set1_ps(16.0f)),
                           _mm256_add_ps(f1, _mm256_and_ps(radius, abs_mask)), _CMP_GE_OQ));
  quick = _mm256_and_ps(quick,
                        _mm256_cmp_ps(_mm256_and_ps(c, abs_mask),
                                      _mm256_mul_ps(_mm256_set1_ps(64.0f * gamma_bound<float>(6)),
                                                    _mm256_add_ps(ff, rr)),
                                      _CMP_GE_OQ));
  if constexpr (Q == Query::Shadow)
    quick = _mm256_and_ps(
        quick, _mm256_cmp_ps(_mm256_mul_ps(t, _mm256_set1_ps(1.0625f)), t_max, _CMP_LT_OQ));
  const uint32_t accepted = pass & uint32_t(_mm256_movemask_ps(quick));
  uint32_t rest = pass & ~accepted;
  if (rest == 0) {
    *t_out = t;
    return accepted;
  }
  // The full bound: intersect_sphere itself, which decides the plain test and the quick
  // acceptance again as above and then the bound.
  alignas(32) float ts[kPacketWidth], limits[kPacketWidth];
  _mm256_store_ps(ts, t);
  _mm256_store_ps(limits, t_max);
  uint32_t hits = accepted;
  for (; rest != 0; rest &= rest - 1) {
    const uint32_t lane = uint32_t(__builtin_ctz(rest));
    float lane_t;
    if (intersect_sphere<Fp32, Q>(sphere, pk.ray(lane), ((far_only >> lane) & 1u) != 0,
                                  limits[lane], &lane_t)) {
      ts[lane] = lane_t;
      hits |= 1u << lane;
    }
  }
  *t_out = _mm256_load_ps(ts);
  return hits;
}

}  // namespace raylab

#pragma GCC pop_options
