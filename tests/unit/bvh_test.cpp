// The BVH (renderers/core/bvh.h, renderers/scene/bvh_build.h): the build's invariants, and
// BvhAccel giving BruteForce's closest hit (t and primitive, exactly) and occlusion answer.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "renderers/core/bvh.h"
#include "renderers/scene/bvh_build.h"
#include "renderers/scene/generator.h"
#include "renderers/scene/scene_json.h"

namespace raylab {
namespace {

bool box_inside(const Vec3f& lo, const Vec3f& hi, const Vec3f& outer_lo, const Vec3f& outer_hi) {
  return lo.x >= outer_lo.x && lo.y >= outer_lo.y && lo.z >= outer_lo.z && hi.x <= outer_hi.x &&
         hi.y <= outer_hi.y && hi.z <= outer_hi.z;
}

// The unpadded box: what the padded ones must contain.
void exact_box(const Scene& scene, uint32_t prim, Vec3f* lo, Vec3f* hi) {
  const uint32_t s = uint32_t(scene.spheres.size());
  if (prim < s) {
    const Vec4f& p = scene.spheres[prim];
    *lo = {p.x - p.w, p.y - p.w, p.z - p.w};
    *hi = {p.x + p.w, p.y + p.w, p.z + p.w};
    return;
  }
  const Vec3u& t = scene.triangles[prim - s];
  const Vec3f v[3] = {scene.vertices[t.x], scene.vertices[t.y], scene.vertices[t.z]};
  *lo = *hi = v[0];
  for (const Vec3f& p : v) {
    *lo = {std::min(lo->x, p.x), std::min(lo->y, p.y), std::min(lo->z, p.z)};
    *hi = {std::max(hi->x, p.x), std::max(hi->y, p.y), std::max(hi->z, p.z)};
  }
}

// Every primitive in exactly one leaf, leaves of 1..4, children inside their parent, each
// primitive's box inside its leaf's, every node reachable once, depth within the stack.
void check_invariants(const Scene& scene, const Bvh& bvh) {
  const uint32_t count = uint32_t(scene.spheres.size() + scene.triangles.size());
  ASSERT_EQ(bvh.prims.size(), count);
  if (count == 0) {
    EXPECT_TRUE(bvh.nodes.empty());
    return;
  }
  ASSERT_FALSE(bvh.nodes.empty());
  std::vector<uint32_t> seen(count, 0), node_visits(bvh.nodes.size(), 0);
  struct Item {
    uint32_t node, depth;
  };
  std::vector<Item> stack{{0, 0}};
  uint32_t leaves = 0, max_depth = 0;
  while (!stack.empty()) {
    const Item it = stack.back();
    stack.pop_back();
    ASSERT_LT(it.node, bvh.nodes.size());
    ++node_visits[it.node];
    const BvhNode& n = bvh.nodes[it.node];
    max_depth = std::max(max_depth, it.depth);
    if (n.count == 0) {
      ASSERT_LT(n.first + 1, bvh.nodes.size()) << "node " << it.node;
      for (uint32_t c = n.first; c <= n.first + 1; ++c) {
        EXPECT_TRUE(box_inside(bvh.nodes[c].lo, bvh.nodes[c].hi, n.lo, n.hi))
            << "child " << c << " of " << it.node;
        stack.push_back({c, it.depth + 1});
      }
      continue;
    }
    ++leaves;
    EXPECT_LE(n.count, 4u);
    ASSERT_LE(uint64_t(n.first) + n.count, bvh.prims.size());
    for (uint32_t k = n.first; k < n.first + n.count; ++k) {
      const uint32_t prim = bvh.prims[k];
      ASSERT_LT(prim, count);
      ++seen[prim];
      Vec3f lo, hi, plo, phi;
      exact_box(scene, prim, &lo, &hi);
      primitive_box(scene, prim, &plo, &phi);
      EXPECT_TRUE(box_inside(lo, hi, plo, phi)) << "padding of " << prim;
      EXPECT_TRUE(box_inside(plo, phi, n.lo, n.hi)) << "primitive " << prim;
    }
  }
  for (uint32_t p = 0; p < count; ++p) ASSERT_EQ(seen[p], 1u) << "primitive " << p;
  for (size_t i = 0; i < node_visits.size(); ++i) ASSERT_EQ(node_visits[i], 1u) << "node " << i;
  EXPECT_EQ(bvh.nodes.size(), 2 * size_t(leaves) - 1);
  EXPECT_EQ(leaves, bvh.leaf_count);
  EXPECT_EQ(max_depth, bvh.depth);
  EXPECT_LE(max_depth, kBvhMaxDepth);
}

Scene random_scene(uint32_t spheres, uint32_t triangles, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> pos(-10, 10), radius(0.01f, 2.0f), jitter(-1.5f, 1.5f);
  Scene scene;
  scene.add_material(Material{});
  scene.add_sphere({0, -10004, 0}, 10000, 0);  // the paper's ground
  for (uint32_t i = 1; i < spheres; ++i)
    scene.add_sphere({pos(rng), pos(rng), pos(rng)}, radius(rng), 0);
  for (uint32_t i = 0; i < triangles; ++i) {
    const Vec3f c{pos(rng), pos(rng), pos(rng)};
    const uint32_t a = scene.add_vertex({c.x + jitter(rng), c.y + jitter(rng), c.z + jitter(rng)});
    const uint32_t b = scene.add_vertex({c.x + jitter(rng), c.y + jitter(rng), c.z + jitter(rng)});
    const uint32_t d = scene.add_vertex({c.x + jitter(rng), c.y + jitter(rng), c.z + jitter(rng)});
    scene.add_triangle(a, b, d, 0);
  }
  // A shared-edge grid in the plane z = 3: rays through its edges tie in t.
  const uint32_t base = uint32_t(scene.vertices.size());
  for (int y = 0; y <= 4; ++y)
    for (int x = 0; x <= 4; ++x) scene.add_vertex({float(x) - 2, float(y) - 2, 3});
  for (uint32_t y = 0; y < 4; ++y)
    for (uint32_t x = 0; x < 4; ++x) {
      const uint32_t v = base + y * 5 + x;
      scene.add_triangle(v, v + 1, v + 6, 0);
      scene.add_triangle(v, v + 6, v + 5, 0);
    }
  return scene;
}

std::vector<Scene> file_scenes() {
  std::vector<Scene> scenes;
  const std::filesystem::path root = std::filesystem::path(RAYLAB_SOURCE_DIR) / "scenes";
  std::vector<std::filesystem::path> files;
  for (const auto& dir : {root, root / "hard"})
    for (const auto& e : std::filesystem::directory_iterator(dir))
      if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    scenes.push_back(load_scene_file(f.string()));
    scenes.back().name = f.filename().string();
  }
  return scenes;
}

// The centre of every primitive's box and its extent, for aiming rays.
struct Bounds {
  Vec3f lo, hi;
};
Bounds scene_bounds(const Scene& scene, bool skip_huge) {
  Bounds b{{1e30f, 1e30f, 1e30f}, {-1e30f, -1e30f, -1e30f}};
  const uint32_t count = uint32_t(scene.spheres.size() + scene.triangles.size());
  for (uint32_t p = 0; p < count; ++p) {
    if (skip_huge && p < scene.spheres.size() && scene.spheres[p].w > 1000) continue;
    Vec3f lo, hi;
    exact_box(scene, p, &lo, &hi);
    b.lo = {std::min(b.lo.x, lo.x), std::min(b.lo.y, lo.y), std::min(b.lo.z, lo.z)};
    b.hi = {std::max(b.hi.x, hi.x), std::max(b.hi.y, hi.y), std::max(b.hi.z, hi.z)};
  }
  return b;
}

template <typename P>
struct Counts {
  uint64_t rays = 0, hits = 0, self_rays = 0, occluded = 0;
};

// Random rays of three kinds: from random points in (and around) the scene's bounds in random
// directions; aimed at a random primitive's centre; and secondary rays leaving a hit point with
// BruteForce's self-intersection bookkeeping. Each gets the closest hit and an occlusion query
// up to a random distance from both accelerators.
template <typename P>
void compare_accels(const Scene& scene, uint32_t ray_count, uint32_t seed, Counts<P>* counts) {
  using T = typename P::Real;
  const Bvh bvh = build_bvh(scene);
  check_invariants(scene, bvh);
  SceneView view = scene.view();
  attach_bvh(view, bvh.view());
  const SceneView brute = scene.view();
  const uint32_t count = uint32_t(scene.spheres.size() + scene.triangles.size());
  if (count == 0) return;
  const Bounds b = scene_bounds(scene, true);
  const Vec3<T> lo(b.lo), hi(b.hi), size = Vec3<T>(b.hi) - Vec3<T>(b.lo);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  std::normal_distribution<double> gauss;
  const auto random_dir = [&] {
    Vec3<T> d(T(gauss(rng)), T(gauss(rng)), T(gauss(rng)));
    return normalize(d);
  };
  const auto random_point = [&] {
    return Vec3<T>(T(lo.x - size.x * 0.25 + unit(rng) * size.x * 1.5),
                   T(lo.y - size.y * 0.25 + unit(rng) * size.y * 1.5),
                   T(lo.z - size.z * 0.25 + unit(rng) * size.z * 1.5));
  };
  for (uint32_t r = 0; r < ray_count; ++r) {
    Ray<T> ray;
    ray.origin = random_point();
    if (r % 3 == 0) {
      ray.dir = random_dir();
    } else {
      const uint32_t prim = uint32_t(unit(rng) * count) % count;
      Vec3f plo, phi;
      exact_box(scene, prim, &plo, &phi);
      Vec3<T> target = (Vec3<T>(plo) + Vec3<T>(phi)) * T(0.5);
      if (prim < scene.spheres.size() && scene.spheres[prim].w > 1000)
        target = Vec3<T>(ray.origin.x, T(plo.y + 0.5 * (phi.y - plo.y)), ray.origin.z);
      const Vec3<T> d = target - ray.origin;
      if (dot(d, d) == T(0)) continue;
      ray.dir = normalize(d);
    }
    const Hit<T> want = BruteForce::closest<P>(brute, ray, T(3.0e38f));
    const Hit<T> got = BvhAccel::closest<P>(view, ray, T(3.0e38f));
    ++counts->rays;
    ASSERT_EQ(got.prim, want.prim) << scene.name << " ray " << r;
    ASSERT_EQ(got.t, want.t) << scene.name << " ray " << r;
    if (want.found()) ++counts->hits;

    const T t_occ = T(unit(rng) * 2.0) * (want.found() ? want.t : T(length(size)));
    ASSERT_EQ(BvhAccel::occluded<P>(view, ray, t_occ), BruteForce::occluded<P>(brute, ray, t_occ))
        << scene.name << " ray " << r;

    if (!want.found()) continue;
    // A secondary ray from the hit point, as Tracer::spawn makes it.
    Ray<T> next;
    next.origin = ray.origin + ray.dir * want.t;
    next.dir = random_dir();
    next.origin_prim = want.prim;
    if (want.prim < scene.spheres.size()) {
      const Vec4f& s = scene.spheres[want.prim];
      const Vec3<T> n = next.origin - Vec3<T>(T(s.x), T(s.y), T(s.z));
      next.origin_inside = dot(n, next.dir) < T(0);
    }
    const Hit<T> want2 = BruteForce::closest<P>(brute, next, T(3.0e38f));
    const Hit<T> got2 = BvhAccel::closest<P>(view, next, T(3.0e38f));
    ++counts->self_rays;
    ASSERT_EQ(got2.prim, want2.prim) << scene.name << " secondary ray " << r;
    ASSERT_EQ(got2.t, want2.t) << scene.name << " secondary ray " << r;
    const T t2 = T(unit(rng) * 2.0) * (want2.found() ? want2.t : T(length(size)));
    const bool occ = BruteForce::occluded<P>(brute, next, t2);
    ASSERT_EQ(BvhAccel::occluded<P>(view, next, t2), occ) << scene.name << " secondary " << r;
    if (occ) ++counts->occluded;
  }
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
  Scene chain;
  chain.add_material(Material{});
  float x = 0;
  for (int i = 0; i < 4000; ++i) {
    const float r = 1e-3f * std::pow(1.003f, float(i));
    chain.add_sphere({x, 0, 0}, r, 0);
    x += 3 * r;
  }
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
