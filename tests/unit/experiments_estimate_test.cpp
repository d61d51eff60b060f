// The cost model: brute-force variants scale with the scene, BVH variants with its logarithm,
// so a dry run of sweep-spheres does not promise days for the fast variants.
#include <gtest/gtest.h>

#include "experiments/estimate.h"

namespace raylab {
namespace {

double frame_seconds(const std::string& variant, uint32_t spheres) {
  const ExperimentSpec spec = parse_spec(R"({
    "name": "t", "scenes": [{"generator": "paper-random", "name": "p", "seed": 1}],
    "axes": {"variant": [")" + variant + R"("], "spheres": [)" +
                                         std::to_string(spheres) + R"(],
             "resolution": "320x180", "spp": 1, "depth": 5, "seed": 1}
  })");
  const std::vector<Point> points = expand_sweep(spec);
  EXPECT_EQ(points.size(), 1u);
  return estimate_frame_seconds(spec, points.at(0), variant, points.at(0).settings);
}

TEST(Estimate, BruteForceScalesWithTheSceneAndTheBvhWithItsLogarithm) {
  const double omp_small = frame_seconds("cpu-omp", 1000),
               omp_big = frame_seconds("cpu-omp", 1000000);
  EXPECT_NEAR(omp_big / omp_small, 1000.0, 10.0);
  const double bvh_small = frame_seconds("cpu-bvh", 1000),
               bvh_big = frame_seconds("cpu-bvh", 1000000);
  EXPECT_LT(bvh_big / bvh_small, 3.0);
  EXPECT_LT(bvh_small, omp_small);
  EXPECT_LT(frame_seconds("cpu-embree", 1000000), omp_big / 100);
}

TEST(Estimate, OnlyTheSerialBaselineRunsOnOneCore) {
  // cpu-bvh runs OpenMP too: never estimated slower per test than cpu-baseline.
  EXPECT_LE(frame_seconds("cpu-omp", 1000), frame_seconds("cpu-baseline", 1000));
}

}  // namespace
}  // namespace raylab
