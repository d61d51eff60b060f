// A tile's eight camera rays at once (AVX2): camera_ray<Fp32>'s arithmetic (renderers/core/
// camera.h), lane by lane, with the pixel jitter's Philox draw eight counters at once (philox8,
// area_light_samples8.h). One at a time they were about 210 instructions a ray in the paper's
// frame, most of it the draw.
//
// Exact: the draw is integer arithmetic; the float steps are camera_ray's operations in its order
// (no FMA in this AVX2 target, its divisions, the square root correctly rounded as sqrtf's).
// tests/unit/bvh8_packet_test.cpp holds every lane to camera_ray.
#pragma once

#include <immintrin.h>

#include <cstdint>

#include "renderers/core/rng.h"
#include "renderers/core/scene_types.h"
#include "renderers/cpu/area_light_samples8.h"

#pragma GCC push_options
#pragma GCC target("avx2")

namespace raylab {

// The camera rays of pixels (x0 + lane % 4, y0 + lane / 4) for sample `sample`, every lane, into
// the origin and dir rows of *out (8 floats each); keyed as camera_ray's RngKey{seed, y * width +
// x, sample}. Lanes outside the image are computed too, on their would-be pixels.
inline void camera_rays8(const Camera& cam, uint32_t width, uint32_t height, uint32_t x0,
                         uint32_t y0, uint32_t spp, uint32_t sample, uint64_t seed,
                         float (*origin)[8], float (*dir)[8]) {
  const __m256i column = _mm256_setr_epi32(0, 1, 2, 3, 0, 1, 2, 3);
  const __m256i row = _mm256_setr_epi32(0, 0, 0, 0, 1, 1, 1, 1);
  const __m256i x = _mm256_add_epi32(_mm256_set1_epi32(int(x0)), column);
  const __m256i y = _mm256_add_epi32(_mm256_set1_epi32(int(y0)), row);
  __m256 jx = _mm256_set1_ps(0.5f), jy = _mm256_set1_ps(0.5f);
  if (spp > 1) {
    // draw(key, 1, PixelJitter): counter (pixel, sample, node 1, purpose | 0 << 8).
    const __m256i pixel = _mm256_add_epi32(_mm256_mullo_epi32(y, _mm256_set1_epi32(int(width))), x);
    __m256i r0, r1;
    philox8(pixel, _mm256_set1_epi32(int(sample)), _mm256_set1_epi32(1),
            _mm256_set1_epi32(int(uint32_t(Purpose::PixelJitter))), uint32_t(seed),
            uint32_t(seed >> 32), &r0, &r1);
    const __m256 scale = _mm256_set1_ps(1.0f / 16777216.0f);
    jx = _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_srli_epi32(r0, 8)), scale);
    jy = _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_srli_epi32(r1, 8)), scale);
  }
  const __m256 tan_half = _mm256_set1_ps(cam.tan_half_fov);
  const __m256 aspect = _mm256_set1_ps(float(width) / float(height));
  const __m256 one = _mm256_set1_ps(1.0f), two = _mm256_set1_ps(2.0f);
  // px = (2 ((x + jx) / width) - 1) tan_half aspect; py = (1 - 2 ((y + jy) / height)) tan_half.
  const __m256 px = _mm256_mul_ps(
      _mm256_mul_ps(
          _mm256_sub_ps(_mm256_mul_ps(two, _mm256_div_ps(_mm256_add_ps(_mm256_cvtepi32_ps(x), jx),
                                                         _mm256_set1_ps(float(width)))),
                        one),
          tan_half),
      aspect);
  const __m256 py = _mm256_mul_ps(
      _mm256_sub_ps(one, _mm256_mul_ps(two, _mm256_div_ps(_mm256_add_ps(_mm256_cvtepi32_ps(y), jy),
                                                          _mm256_set1_ps(float(height))))),
      tan_half);
  // d = (right px + up py) + forward, then d (1 / sqrt(d.d)).
  const float right[3] = {cam.right.x, cam.right.y, cam.right.z};
  const float up[3] = {cam.up.x, cam.up.y, cam.up.z};
  const float forward[3] = {cam.forward.x, cam.forward.y, cam.forward.z};
  const float position[3] = {cam.position.x, cam.position.y, cam.position.z};
  __m256 d[3];
  for (uint32_t a = 0; a < 3; ++a)
    d[a] = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(right[a]), px),
                                       _mm256_mul_ps(_mm256_set1_ps(up[a]), py)),
                         _mm256_set1_ps(forward[a]));
  const __m256 inv =
      _mm256_div_ps(one, _mm256_sqrt_ps(_mm256_add_ps(
                             _mm256_add_ps(_mm256_mul_ps(d[0], d[0]), _mm256_mul_ps(d[1], d[1])),
                             _mm256_mul_ps(d[2], d[2]))));
  for (uint32_t a = 0; a < 3; ++a) {
    _mm256_storeu_ps(dir[a], _mm256_mul_ps(d[a], inv));
    _mm256_storeu_ps(origin[a], _mm256_set1_ps(position[a]));
  }
}

}  // namespace raylab

#pragma GCC pop_options
