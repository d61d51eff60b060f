// Checks shared by the tests of the BVH builders (tests/unit/bvh_test.cpp for the binned-SAH
// build, lbvh_test.cpp for the LBVH): a tree's invariants, and BvhAccel over it against
// BruteForce on random rays, plus the scenes they run on.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "renderers/core/bvh.h"
#include "renderers/core/intersect.h"
#include "renderers/scene/bvh_build.h"
#include "renderers/scene/scene_json.h"

namespace raylab::testing {

inline bool box_inside(const Vec3f& lo, const Vec3f& hi, const Vec3f& outer_lo,
                       const Vec3f& outer_hi) {
  return lo.x >= outer_lo.x && lo.y >= outer_lo.y && lo.z >= outer_lo.z && hi.x <= outer_hi.x &&
         hi.y <= outer_hi.y && hi.z <= outer_hi.z;
}

// The unpadded box: what the padded ones must contain.
inline void exact_box(const Scene& scene, uint32_t prim, Vec3f* lo, Vec3f* hi) {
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

// Every primitive in exactly one leaf, leaves of 1..max_leaf, children inside their parent, each
// primitive's box inside its leaf's, every node reachable once, depth within the stack.
inline void check_invariants(const Scene& scene, const Bvh& bvh, uint32_t max_leaf = 4) {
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
    EXPECT_LE(n.count, max_leaf);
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

inline Scene random_scene(uint32_t spheres, uint32_t triangles, uint32_t seed) {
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

// 4000 spheres along x, each 0.3% larger than the last and 3 radii on: SAH would peel one a
// level, so the depth limit must hold (and traversal stay exact).
inline Scene sphere_chain() {
  Scene chain;
  chain.add_material(Material{});
  float x = 0;
  for (int i = 0; i < 4000; ++i) {
    const float r = 1e-3f * std::pow(1.003f, float(i));
    chain.add_sphere({x, 0, 0}, r, 0);
    x += 3 * r;
  }
  chain.name = "chain";
  return chain;
}

inline std::vector<Scene> file_scenes() {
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
inline Bounds scene_bounds(const Scene& scene, bool skip_huge) {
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

// A secondary ray in direction `dir` leaving the hit `hit` of `ray`, as Tracer::shade_node
// spawns one: from the hit point's offset origin on the side `dir` leaves (float_error.h),
// remembering the primitive, inside a sphere when it goes into it.
template <typename P>
Ray<typename P::Real> spawned_ray(const SceneView& scene, const Ray<typename P::Real>& ray,
                                  const Hit<typename P::Real>& hit,
                                  const Vec3<typename P::Real>& dir) {
  using T = typename P::Real;
  SurfacePoint<T> sp;
  if (hit.prim < scene.sphere_count) {
    sp = sphere_point<P>(scene.spheres[hit.prim], ray, hit.t);
  } else {
    const Vec3u t = scene.triangles[hit.prim - scene.sphere_count];
    sp = triangle_point<P>(scene.vertices[t.x], scene.vertices[t.y], scene.vertices[t.z], ray,
                           hit.t);
  }
  const Vec3<T> side = dot(sp.normal, dir) > T(0) ? sp.normal : -sp.normal;
  Ray<T> next;
  next.origin = offset_origin(sp.p, side, offset_distance(side, sp.error));
  next.dir = dir;
  next.origin_prim = hit.prim;
  next.origin_inside = hit.prim < scene.sphere_count && dot(sp.normal, dir) < T(0);
  return next;
}

template <typename P>
struct Counts {
  uint64_t rays = 0, hits = 0, self_rays = 0, occluded = 0;
};

// Random rays of three kinds: from random points in (and around) the scene's bounds in random
// directions; aimed at a random primitive's centre; and secondary rays leaving a hit point with
// BruteForce's self-intersection bookkeeping. Each gets the closest hit and an occlusion query
// up to a random distance from Accel over `view` (the scene's view with Accel's structure
// attached) and from BruteForce, which must agree exactly.
template <typename P, typename Accel>
void compare_accel_on_view(const Scene& scene, const SceneView& view, uint32_t ray_count,
                           uint32_t seed, Counts<P>* counts) {
  using T = typename P::Real;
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
    const Hit<T> got = Accel::template closest<P>(view, ray, T(3.0e38f));
    ++counts->rays;
    ASSERT_EQ(got.prim, want.prim) << scene.name << " ray " << r;
    ASSERT_EQ(got.t, want.t) << scene.name << " ray " << r;
    if (want.found()) ++counts->hits;

    const T t_occ = T(unit(rng) * 2.0) * (want.found() ? want.t : T(length(size)));
    ASSERT_EQ(Accel::template occluded<P>(view, ray, t_occ),
              BruteForce::occluded<P>(brute, ray, t_occ))
        << scene.name << " ray " << r;

    if (!want.found()) continue;
    // A secondary ray from the hit point, as the tracer spawns it.
    const Ray<T> next = spawned_ray<P>(brute, ray, want, random_dir());
    const Hit<T> want2 = BruteForce::closest<P>(brute, next, T(3.0e38f));
    const Hit<T> got2 = Accel::template closest<P>(view, next, T(3.0e38f));
    ++counts->self_rays;
    ASSERT_EQ(got2.prim, want2.prim) << scene.name << " secondary ray " << r;
    ASSERT_EQ(got2.t, want2.t) << scene.name << " secondary ray " << r;
    const T t2 = T(unit(rng) * 2.0) * (want2.found() ? want2.t : T(length(size)));
    const bool occ = BruteForce::occluded<P>(brute, next, t2);
    ASSERT_EQ(Accel::template occluded<P>(view, next, t2), occ) << scene.name << " secondary " << r;
    if (occ) ++counts->occluded;
  }
}

// BvhAccel over `bvh` against BruteForce, as compare_accel_on_view.
template <typename P>
void compare_accels(const Scene& scene, const Bvh& bvh, uint32_t ray_count, uint32_t seed,
                    Counts<P>* counts) {
  SceneView view = scene.view();
  attach_bvh(view, bvh.view());
  compare_accel_on_view<P, BvhAccel>(scene, view, ray_count, seed, counts);
}

}  // namespace raylab::testing
