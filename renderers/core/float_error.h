// Floating-point error bounds for spawning rays (docs/model.md, "Spawning rays"), after pbrt-v4
// (Pharr, Jakob, Humphreys, section 6.8): every hit point carries a conservative bound on the
// rounding error of each of its coordinates, and a ray leaving it starts outside that box, on
// the side it leaves, so it can neither be rounded back through its own surface nor meet a
// coplanar neighbour or a coincident twin a rounding error away. Host and device, any precision:
// the constants are of the arithmetic's own type, so float code stays free of doubles.
#pragma once

#include <cstdint>
#include <cstring>
#include <type_traits>
// Host code compiled for x86 with SSE2 (every x86-64 build); never the device's.
#if defined(__SSE2__) && !defined(__CUDA_ARCH__)
#define RAYLAB_HOST_SSE2 1
#include <emmintrin.h>
#endif

#include "hd.h"
#include "precision.h"
#include "vec.h"

namespace raylab {

// Unit roundoff u = 2^-p (half the machine epsilon): |fl(a op b) - a op b| <= u |a op b|.
template <typename T>
struct Rounding;
template <>
struct Rounding<float> {
  static constexpr float u = 5.9604644775390625e-08f;  // 2^-24
};
template <>
struct Rounding<double> {
  static constexpr double u = 1.1102230246251565e-16;  // 2^-53
};

// gamma(n) = n u / (1 - n u) bounds the relative error of n successive roundings (Higham),
// computed in the arithmetic's own type as pbrt-v4 does: n u is exact and 1 - n u at most 1,
// so the rounded quotient is never below n u, which is what the bounds below need to first
// order (their second-order terms are what gamma's denominator covers).
template <typename T>
RAYLAB_HD constexpr T gamma_bound(int n) {
  return (T(n) * Rounding<T>::u) / (T(1) - T(n) * Rounding<T>::u);
}

// The next representable value above / below v (pbrt-v4's NextFloatUp/Down): bit arithmetic,
// so the device needs no libm call. +inf stays +inf; -0 steps from +0.
RAYLAB_HD RAYLAB_INLINE uint32_t float_bits(float v) {
#ifdef __CUDA_ARCH__
  return __float_as_uint(v);
#else
  uint32_t u;
  std::memcpy(&u, &v, sizeof u);
  return u;
#endif
}
RAYLAB_HD RAYLAB_INLINE float float_from_bits(uint32_t u) {
#ifdef __CUDA_ARCH__
  return __uint_as_float(u);
#else
  float v;
  std::memcpy(&v, &u, sizeof v);
  return v;
#endif
}
RAYLAB_HD RAYLAB_INLINE uint64_t float_bits(double v) {
#ifdef __CUDA_ARCH__
  return static_cast<uint64_t>(__double_as_longlong(v));
#else
  uint64_t u;
  std::memcpy(&u, &v, sizeof u);
  return u;
#endif
}
RAYLAB_HD RAYLAB_INLINE double float_from_bits(uint64_t u) {
#ifdef __CUDA_ARCH__
  return __longlong_as_double(static_cast<long long>(u));
#else
  double v;
  std::memcpy(&v, &u, sizeof v);
  return v;
#endif
}

template <typename T>
RAYLAB_HD RAYLAB_INLINE T next_float_up(T v) {
  if (!(v == v) || (v > T(0) && v * T(0.5) == v)) return v;  // NaN or +inf: unchanged
  if (v == T(0)) v = T(0);                                   // -0 -> +0
  auto bits = float_bits(v);
  bits = v >= T(0) ? bits + 1 : bits - 1;
  return float_from_bits(bits);
}
template <typename T>
RAYLAB_HD RAYLAB_INLINE T next_float_down(T v) {
  if (!(v == v) || (v < T(0) && v * T(0.5) == v)) return v;  // NaN or -inf: unchanged
  if (v == T(0)) v = -T(0);                                  // +0 -> -0
  auto bits = float_bits(v);
  bits = v > T(0) ? bits - 1 : bits + 1;
  return float_from_bits(bits);
}

// fabs, not v < 0 ? -v : v: the comparison compiles to a branch per coordinate on the host, on
// signs as good as random per hit (six in sphere_point, three in offset_distance); fabs is one
// AND. (They differ only on -0, which is 0 in every bound these feed.)
template <typename T>
RAYLAB_HD RAYLAB_INLINE Vec3<T> abs3(const Vec3<T>& v) {
  return {math_abs(v.x), math_abs(v.y), math_abs(v.z)};
}

// A point computed with rounding, and a bound on each coordinate's error: the true point lies
// in the box p +- error. With the unit geometric normal of the surface it lies on.
template <typename T>
struct SurfacePoint {
  Vec3<T> p;
  Vec3<T> error;
  Vec3<T> normal;
};

// How far along the unit normal n the error box of a point reaches: the offset that takes an
// origin out of the box (pbrt-v4: d = dot(|n|, error)).
template <typename T>
RAYLAB_HD RAYLAB_INLINE T offset_distance(const Vec3<T>& n, const Vec3<T>& error) {
  const Vec3<T> a = abs3(n);
  return a.x * error.x + a.y * error.y + a.z * error.z;
}

// The origin of a ray leaving p on the side of the unit normal n: p + d n, each coordinate then
// rounded one step further away from p, so the sum's own rounding cannot bring it back into the
// error box (pbrt-v4's OffsetRayOrigin, with the side chosen by the caller). This is the
// definition; on x86 hosts, float points take offset_origin_sse below, which gives the same bits.
template <typename T>
RAYLAB_HD RAYLAB_INLINE Vec3<T> offset_origin_scalar(const Vec3<T>& p, const Vec3<T>& n, T d) {
  const Vec3<T> offset = n * d;
  Vec3<T> o = p + offset;
  o.x = offset.x > T(0) ? next_float_up(o.x) : (offset.x < T(0) ? next_float_down(o.x) : o.x);
  o.y = offset.y > T(0) ? next_float_up(o.y) : (offset.y < T(0) ? next_float_down(o.y) : o.y);
  o.z = offset.z > T(0) ? next_float_up(o.z) : (offset.z < T(0) ? next_float_down(o.z) : o.z);
  return o;
}

#ifdef RAYLAB_HOST_SSE2
// offset_origin_scalar for float, the three coordinates in one SSE register and no branch: on
// the host the scalar form compiled to about 60 instructions and six data-dependent branches a
// call (one per shading point and bounce: reports/baselines/spawn-cost-cpu-xeon-2core.md). The
// step of one float away from p is +1 or -1 on the bit pattern: +1 where o and the offset have
// the same sign (away from zero), -1 where they differ (towards it); an o of +-0 first takes the
// offset's sign, so its step goes to the offset's side. No step where the offset is +-0, where
// o is NaN, or where it is infinite and the step would go beyond (an infinity stepped towards
// zero is the largest float, as in the scalar form). tests/unit/spawning_test.cpp holds it to
// the scalar form, bit for bit.
RAYLAB_FORCE_INLINE Vec3<float> offset_origin_sse(const Vec3<float>& p, const Vec3<float>& n,
                                                  float d) {
  const __m128 offset = _mm_mul_ps(_mm_setr_ps(n.x, n.y, n.z, 0.0f), _mm_set1_ps(d));
  const __m128i o = _mm_castps_si128(_mm_add_ps(_mm_setr_ps(p.x, p.y, p.z, 0.0f), offset));
  const __m128i off = _mm_castps_si128(offset);
  const __m128i zero = _mm_setzero_si128(), sign = _mm_set1_epi32(INT32_MIN);
  const __m128i exponent = _mm_set1_epi32(0x7f800000);
  const __m128i o_is_zero = _mm_cmpeq_epi32(_mm_slli_epi32(o, 1), zero);
  const __m128i signed_o = _mm_or_si128(_mm_andnot_si128(o_is_zero, o),
                                        _mm_and_si128(o_is_zero, _mm_and_si128(off, sign)));
  const __m128i step =
      _mm_or_si128(_mm_srai_epi32(_mm_xor_si128(signed_o, off), 31), _mm_set1_epi32(1));
  const __m128i magnitude = _mm_andnot_si128(sign, o);
  const __m128i beyond_infinity =
      _mm_and_si128(_mm_cmpeq_epi32(magnitude, exponent), _mm_cmpgt_epi32(step, zero));
  const __m128i keep =
      _mm_or_si128(_mm_or_si128(_mm_cmpeq_epi32(_mm_slli_epi32(off, 1), zero), beyond_infinity),
                   _mm_cmpgt_epi32(magnitude, exponent));  // NaN
  const __m128i stepped = _mm_add_epi32(signed_o, step);
  const __m128 r =
      _mm_castsi128_ps(_mm_or_si128(_mm_and_si128(keep, o), _mm_andnot_si128(keep, stepped)));
  alignas(16) float out[4];
  _mm_store_ps(out, r);
  return {out[0], out[1], out[2]};
}
#endif

template <typename T>
RAYLAB_HD RAYLAB_INLINE Vec3<T> offset_origin(const Vec3<T>& p, const Vec3<T>& n, T d) {
#ifdef RAYLAB_HOST_SSE2
  if constexpr (std::is_same_v<T, float>) return offset_origin_sse(p, n, d);
#endif
  return offset_origin_scalar(p, n, d);
}

}  // namespace raylab
