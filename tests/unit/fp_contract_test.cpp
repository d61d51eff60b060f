// The host build keeps each product rounded on its own even where the target has FMA: a build
// for -march=native lets GCC contract a * b - c * d into one fused multiply-add, and then
// edge_function is no longer exactly antisymmetric, which the watertight triangle test and the
// light-on-surface case depend on (renderers/core/precision.h, docs/model.md). The function
// below is compiled for FMA (the target attribute) with edge_function inlined into it, as a
// -march=native build compiles every caller; -ffp-contract=off (CMakeLists.txt) is what keeps
// it exact. Without that flag 34% of these draws fail on an x86 host with FMA.
#include <gtest/gtest.h>

#include <random>

#include "renderers/core/intersect.h"

namespace raylab {
namespace {

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define RAYLAB_TEST_FMA 1
__attribute__((target("fma"))) float edge_function_fma_target(float px, float py, float qx,
                                                              float qy) {
  return edge_function(px, py, qx, qy);
}
__attribute__((target("fma"))) double edge_function_fma_target(double px, double py, double qx,
                                                               double qy) {
  return edge_function(px, py, qx, qy);
}
#endif

TEST(FpContraction, EdgeFunctionStaysAntisymmetricWhenCompiledForFma) {
#ifndef RAYLAB_TEST_FMA
  GTEST_SKIP() << "not an x86-64 GCC or Clang build";
#else
  if (!__builtin_cpu_supports("fma")) GTEST_SKIP() << "this CPU has no FMA";
  std::mt19937 rng(20261222);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int i = 0; i < 100000; ++i) {
    const float px = u(rng), py = u(rng), qx = u(rng), qy = u(rng);
    ASSERT_EQ(-edge_function_fma_target(px, py, qx, qy), edge_function_fma_target(qx, qy, px, py))
        << "draw " << i << ": contracted into an fma (is -ffp-contract=off gone?)";
    const double dx = double(qx) / 3, dy = double(qy) / 7;
    ASSERT_EQ(-edge_function_fma_target(double(px), double(py), dx, dy),
              edge_function_fma_target(dx, dy, double(px), double(py)))
        << "draw " << i << " (double)";
  }
#endif
}

}  // namespace
}  // namespace raylab
