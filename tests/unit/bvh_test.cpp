// The BVH (renderers/core/bvh.h, renderers/scene/bvh_build.h): the build's invariants, and
// BvhAccel giving BruteForce's closest hit (t and primitive, exactly) and occlusion answer.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "renderers/core/bvh.h"
#include "renderers/scene/bvh_build.h"
#include "renderers/scene/generator.h"
#include "tests/support/bvh_checks.h"

namespace raylab {
namespace {

using testing::check_invariants;
using testing::Counts;
using testing::file_scenes;
using testing::random_scene;

// The SAH build of `scene`, checked, then BvhAccel over it against BruteForce.
template <typename P>
void compare_accels(const Scene& scene, uint32_t ray_count, uint32_t seed, Counts<P>* counts) {
  const Bvh bvh = build_bvh(scene);
  check_invariants(scene, bvh);
  testing::compare_accels<P>(scene, bvh, ray_count, seed, counts);
}

TEST(BvhBuild, InvariantsOnRandomAndFileScenes) {
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const Scene scene = random_scene(300 * seed, 200 * seed, seed);
    check_invariants(scene, build_bvh(scene));
  }
  const Scene bench = generate_paper_scene(1000, 1);
  check_invariants(bench, build_bvh(bench));
  for (const Scene& scene : file_scenes()) {
    SCOPED_TRACE(scene.name);
    check_invariants(scene, build_bvh(scene));
  }
}

TEST(BvhBuild, DegenerateScenes) {
  Scene empty;
  const Bvh none = build_bvh(empty);
  EXPECT_TRUE(none.nodes.empty());
  check_invariants(empty, none);

  // Coincident centroids: SAH cannot split, median splits must, within the depth limit.
  Scene same;
  same.add_material(Material{});
  for (int i = 0; i < 5000; ++i) same.add_sphere({1, 2, 3}, 0.5f + float(i % 7) * 0.01f, 0);
  const Bvh bvh = build_bvh(same);
  check_invariants(same, bvh);

  // A single sphere and a single triangle at the origin.
  Scene one;
  one.add_material(Material{});
  one.add_sphere({0, 0, 0}, 1, 0);
  check_invariants(one, build_bvh(one));
  Scene flat;
  flat.add_material(Material{});
  flat.add_triangle(flat.add_vertex({0, 0, 0}), flat.add_vertex({1, 0, 0}),
                    flat.add_vertex({0, 1, 0}), 0);
  check_invariants(flat, build_bvh(flat));
}

// A long chain of spheres of doubling size along one axis: SAH would peel one per level; the
// depth limit must hold and traversal must stay exact.
TEST(BvhBuild, DepthLimitHoldsOnSkewedScenes) {
  const Scene chain = testing::sphere_chain();
  const Bvh bvh = build_bvh(chain);
  check_invariants(chain, bvh);
  Counts<Fp32> counts;
  compare_accels<Fp32>(chain, 3000, 5, &counts);
}

TEST(BvhAccel, ClosestAndOccludedEqualBruteForceOnRandomScenes) {
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const Scene scene = random_scene(200 * seed, 150 * seed, seed + 10);
    Counts<Fp32> c32;
    Counts<Fp64> c64;
    compare_accels<Fp32>(scene, 4000, seed, &c32);
    compare_accels<Fp64>(scene, 4000, seed, &c64);
    EXPECT_GT(c32.hits, c32.rays / 3);
    EXPECT_GT(c32.occluded, 0u);
    std::printf(
        "[ bvh      ] seed %u: fp32 %llu rays (%llu hits, %llu secondary), fp64 %llu rays\n", seed,
        (unsigned long long)c32.rays, (unsigned long long)c32.hits,
        (unsigned long long)c32.self_rays, (unsigned long long)c64.rays);
  }
}

TEST(BvhAccel, ClosestAndOccludedEqualBruteForceOnFileScenes) {
  for (const Scene& scene : file_scenes()) {
    SCOPED_TRACE(scene.name);
    Counts<Fp32> c32;
    Counts<Fp64> c64;
    compare_accels<Fp32>(scene, 2000, 3, &c32);
    compare_accels<Fp64>(scene, 2000, 4, &c64);
  }
  const Scene bench = generate_paper_scene(1000, 1);
  Counts<Fp32> c32;
  Counts<Fp64> c64;
  compare_accels<Fp32>(bench, 5000, 6, &c32);
  compare_accels<Fp64>(bench, 5000, 7, &c64);
}

// Above 65536 primitives the build's subtrees go in parallel: the same checks on such a scene.
TEST(BvhAccel, ParallelBuildIsExactToo) {
  Scene scene = random_scene(60000, 20000, 21);
  scene.name = "80k primitives";
  const Bvh a = build_bvh(scene), b = build_bvh(scene);
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  EXPECT_EQ(a.prims, b.prims);  // deterministic
  Counts<Fp32> c32;
  Counts<Fp64> c64;
  compare_accels<Fp32>(scene, 300, 22, &c32);
  compare_accels<Fp64>(scene, 200, 23, &c64);
  EXPECT_GT(c32.hits, 0u);
}

TEST(BvhAccel, EmptyBvhFallsBackToBruteForce) {
  const Scene scene = random_scene(50, 20, 9);
  const SceneView view = scene.view();  // no BVH attached
  Ray<float> ray;
  ray.origin = {0, 0, -30};
  ray.dir = {0, 0, 1};
  const Hit<float> a = BvhAccel::closest<Fp32>(view, ray, 3e38f);
  const Hit<float> b = BruteForce::closest<Fp32>(view, ray, 3e38f);
  EXPECT_EQ(a.prim, b.prim);
  EXPECT_EQ(a.t, b.t);
}

TEST(BvhBuild, MillionSpheresBuildTime) {
  const Scene scene = generate_paper_scene(1000000, 1);
  const Bvh bvh = build_bvh(scene);
  std::printf(
      "[ bvh      ] 1000001 spheres: build %.1f ms, %zu nodes (%zu MB), depth %u, %u leaves\n",
      bvh.build_ms, bvh.nodes.size(), bvh.nodes.size() * sizeof(BvhNode) >> 20, bvh.depth,
      bvh.leaf_count);
  RecordProperty("build_ms_1M_spheres", std::to_string(bvh.build_ms));
  check_invariants(scene, bvh);
  EXPECT_EQ(bvh.prims.size(), scene.spheres.size());
  EXPECT_LE(bvh.depth, kBvhMaxDepth);
  EXPECT_EQ(bvh.nodes.size(), 2 * size_t(bvh.leaf_count) - 1);
}

}  // namespace
}  // namespace raylab
