// Arithmetic policies. Every variant runs the same tracer (tracer.h) with one of these:
//   Fp32               the paper's float arithmetic, done right (cuda-fixed and after)
//   Fp64               the reference: double everywhere, the ground truth for error
//   Fp32DoubleLeaks    the paper's CUDA baseline: float data, but double literals and double
//                      math calls promote part of the float work to double (section 4.2 found
//                      them with flop_count_dp). The tracer writes Lit(x) where the paper's
//                      code had a bare double literal, so the leaks sit where the paper's did.
#pragma once

#include <cmath>

#include "hd.h"

namespace raylab {

struct Fp32 {
  using Real = float;
  using Lit = float;
  static constexpr const char* name = "fp32";
};

struct Fp64 {
  using Real = double;
  using Lit = double;
  static constexpr const char* name = "fp64";
};

struct Fp32DoubleLeaks {
  using Real = float;
  using Lit = double;
  static constexpr const char* name = "fp32 with fp64 leaks";
};

// Overloads, not templates, so device code calls the float intrinsics for float arguments and
// a double argument really is computed in double.
RAYLAB_HD RAYLAB_INLINE float math_sqrt(float x) {
  return sqrtf(x);
}
RAYLAB_HD RAYLAB_INLINE double math_sqrt(double x) {
  return ::sqrt(x);
}
RAYLAB_HD RAYLAB_INLINE float math_pow(float x, float y) {
  return powf(x, y);
}
RAYLAB_HD RAYLAB_INLINE double math_pow(double x, double y) {
  return ::pow(x, y);
}
RAYLAB_HD RAYLAB_INLINE float math_tan(float x) {
  return tanf(x);
}
RAYLAB_HD RAYLAB_INLINE double math_tan(double x) {
  return ::tan(x);
}
RAYLAB_HD RAYLAB_INLINE float math_abs(float x) {
  return fabsf(x);
}
RAYLAB_HD RAYLAB_INLINE double math_abs(double x) {
  return ::fabs(x);
}

// a * b rounded on its own, for a product whose rounding a decision depends on: nvcc contracts a
// product and the add or subtraction that takes it into one fused multiply-add by default
// (--fmad=true), in float and double alike, and the fma skips the product's rounding; __fmul_rn
// and __dmul_rn are never contracted. On the host the plain product is kept whole by
// -ffp-contract=off (CMakeLists.txt), which a build with -mfma (-march=native) needs: GCC
// contracts there by default.
RAYLAB_HD RAYLAB_INLINE float mul_rn(float a, float b) {
#ifdef __CUDA_ARCH__
  return __fmul_rn(a, b);
#else
  return a * b;
#endif
}
RAYLAB_HD RAYLAB_INLINE double mul_rn(double a, double b) {
#ifdef __CUDA_ARCH__
  return __dmul_rn(a, b);
#else
  return a * b;
#endif
}

}  // namespace raylab
