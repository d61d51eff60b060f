// Eight area-light samples at once (AVX2): Tracer::light_sample's arithmetic for an area light
// (renderers/core/tracer.h), lane by lane, each lane one (point, sample) pair, so the tile
// tracer (tile_tracer.h) draws a tile's light samples eight at a time instead of one. In the
// paper's frame a sample's Philox draw and geometry were about 270 instructions one at a time.
//
// Exact: Philox4x32-10 is integer arithmetic, done here eight counters at once with the same
// words (philox8); the float steps are light_sample's own operations in its order (no FMA in
// this AVX2 target, division where it divides, the square root correctly rounded as sqrtf's),
// and its comparisons, ordered as there. tests/unit/packet_shading_test.cpp holds every lane to
// light_sample and philox4x32_10.
#pragma once

#include <immintrin.h>

#include <cstdint>

#include "renderers/core/rng.h"
#include "renderers/core/scene_types.h"

#pragma GCC push_options
#pragma GCC target("avx2")

namespace raylab {

// mulhilo32 of each lane of a by k: the low and high words of the 64-bit products.
inline void mulhilo8(__m256i a, __m256i k, __m256i* lo, __m256i* hi) {
  const __m256i even = _mm256_mul_epu32(a, k);
  const __m256i odd = _mm256_mul_epu32(_mm256_srli_epi64(a, 32), k);
  *lo = _mm256_blend_epi32(even, _mm256_slli_epi64(odd, 32), 0xaa);
  *hi = _mm256_blend_epi32(_mm256_srli_epi64(even, 32), odd, 0xaa);
}

// philox4x32_10 (rng.h) of eight counters (c0..c3 lane by lane) under one key: words 0 and 1 of
// each result, the two a light sample uses.
inline void philox8(__m256i c0, __m256i c1, __m256i c2, __m256i c3, uint32_t k0, uint32_t k1,
                    __m256i* w0, __m256i* w1) {
  const __m256i mul0 = _mm256_set1_epi32(int(0xD2511F53u)),
                mul1 = _mm256_set1_epi32(int(0xCD9E8D57u));
  for (int round = 0; round < 10; ++round) {
    __m256i lo0, hi0, lo1, hi1;
    mulhilo8(c0, mul0, &lo0, &hi0);
    mulhilo8(c2, mul1, &lo1, &hi1);
    const __m256i n0 = _mm256_xor_si256(_mm256_xor_si256(hi1, c1), _mm256_set1_epi32(int(k0)));
    const __m256i n2 = _mm256_xor_si256(_mm256_xor_si256(hi0, c3), _mm256_set1_epi32(int(k1)));
    c0 = n0;
    c1 = lo1;
    c2 = n2;
    c3 = lo0;
    k0 += 0x9E3779B9u;
    k1 += 0xBB67AE85u;
  }
  *w0 = c0;
  *w1 = c1;
}

// The inputs of eight samples: per lane the pixel (the RngKey's), the sample (sx, sy) of the
// light's n_side x n_side, the shaded point, its normal on the arrival side, and its offset.
struct alignas(32) AreaSampleInputs {
  uint32_t pixel[8];
  uint32_t sx[8], sy[8];
  float p[3][8];
  float n[3][8];
  float offset[8];
};

// light_sample's results: bit i of the return set where lane i's sample gives something, with
// its direction, distance and N.L.
struct alignas(32) AreaSampleOutputs {
  float to_light[3][8];
  float dist[8];
  float n_dot_l[8];
};

// Tracer::light_sample for area light `li` (samples n_side x n_side) of the eight lanes of `in`
// (those of `lanes`), keyed as draw(RngKey{seed, pixel, sample}, node, AreaLightSample,
// li << 12 | sy * n_side + sx).
inline uint32_t area_light_samples8(const Light& light, uint32_t li, uint32_t n_side, uint64_t seed,
                                    uint32_t sample, uint32_t node, const AreaSampleInputs& in,
                                    uint32_t lanes, AreaSampleOutputs* out) {
  const __m256i sx = _mm256_load_si256(reinterpret_cast<const __m256i*>(in.sx));
  const __m256i sy = _mm256_load_si256(reinterpret_cast<const __m256i*>(in.sy));
  const __m256i side = _mm256_set1_epi32(int(n_side));
  // sub = li << 12 | (sy * n_side + sx); counter word 3 = purpose | sub << 8.
  const __m256i sub = _mm256_or_si256(_mm256_set1_epi32(int(li << 12)),
                                      _mm256_add_epi32(_mm256_mullo_epi32(sy, side), sx));
  const __m256i c3 = _mm256_or_si256(_mm256_set1_epi32(int(uint32_t(Purpose::AreaLightSample))),
                                     _mm256_slli_epi32(sub, 8));
  __m256i r0, r1;
  philox8(_mm256_load_si256(reinterpret_cast<const __m256i*>(in.pixel)),
          _mm256_set1_epi32(int(sample)), _mm256_set1_epi32(int(node)), c3, uint32_t(seed),
          uint32_t(seed >> 32), &r0, &r1);
  // u = (sx + unit(r0)) / n_side - 0.5, v likewise; unit(bits) = float(bits >> 8) * 2^-24.
  const __m256 scale = _mm256_set1_ps(1.0f / 16777216.0f), half = _mm256_set1_ps(0.5f);
  const __m256 fside = _mm256_set1_ps(float(n_side));
  const __m256 u = _mm256_sub_ps(
      _mm256_div_ps(
          _mm256_add_ps(_mm256_cvtepi32_ps(sx),
                        _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_srli_epi32(r0, 8)), scale)),
          fside),
      half);
  const __m256 v = _mm256_sub_ps(
      _mm256_div_ps(
          _mm256_add_ps(_mm256_cvtepi32_ps(sy),
                        _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_srli_epi32(r1, 8)), scale)),
          fside),
      half);
  // target = (position + u_axis u) + v_axis v; d = target - p.
  const float pos[3] = {light.position.x, light.position.y, light.position.z};
  const float ua[3] = {light.u_axis.x, light.u_axis.y, light.u_axis.z};
  const float va[3] = {light.v_axis.x, light.v_axis.y, light.v_axis.z};
  __m256 d[3];
  for (uint32_t a = 0; a < 3; ++a) {
    const __m256 target = _mm256_add_ps(
        _mm256_add_ps(_mm256_set1_ps(pos[a]), _mm256_mul_ps(_mm256_set1_ps(ua[a]), u)),
        _mm256_mul_ps(_mm256_set1_ps(va[a]), v));
    d[a] = _mm256_sub_ps(target, _mm256_load_ps(in.p[a]));
  }
  const __m256 nx = _mm256_load_ps(in.n[0]), ny = _mm256_load_ps(in.n[1]),
               nz = _mm256_load_ps(in.n[2]);
  const auto dot_n = [&](__m256 x, __m256 y, __m256 z) {
    return _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(nx, x), _mm256_mul_ps(ny, y)),
                         _mm256_mul_ps(nz, z));
  };
  // if (!(dot(n, d) > offset)) nothing.
  uint32_t valid = lanes & uint32_t(_mm256_movemask_ps(_mm256_cmp_ps(
                               dot_n(d[0], d[1], d[2]), _mm256_load_ps(in.offset), _CMP_GT_OQ)));
  if (valid == 0) return 0;
  const __m256 dist = _mm256_sqrt_ps(
      _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(d[0], d[0]), _mm256_mul_ps(d[1], d[1])),
                    _mm256_mul_ps(d[2], d[2])));
  const __m256 inv = _mm256_div_ps(_mm256_set1_ps(1.0f), dist);
  __m256 to_light[3];
  for (uint32_t a = 0; a < 3; ++a) {
    to_light[a] = _mm256_mul_ps(d[a], inv);
    _mm256_store_ps(out->to_light[a], to_light[a]);
  }
  const __m256 n_dot_l = dot_n(to_light[0], to_light[1], to_light[2]);
  // if (n_dot_l <= 0) nothing: kept where !(n_dot_l <= 0).
  valid &= uint32_t(_mm256_movemask_ps(_mm256_cmp_ps(n_dot_l, _mm256_setzero_ps(), _CMP_NLE_UQ)));
  _mm256_store_ps(out->dist, dist);
  _mm256_store_ps(out->n_dot_l, n_dot_l);
  return valid;
}

}  // namespace raylab

#pragma GCC pop_options
