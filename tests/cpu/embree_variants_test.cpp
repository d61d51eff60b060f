// cpu-embree (renderers/cpu/embree_accel.h): the shared tracer over Embree must give
// `reference`'s image within the float tolerance on the paper's scenes (the hard cases are in
// hard_cases_test.cpp), and EmbreeAccel must answer BruteForce's closest hit and occlusion ray
// by ray: spheres exactly (they are our own test in a user geometry), triangles up to Embree's
// rounding, and never the primitive a ray leaves (no acne without an epsilon).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "renderers/registry.h"
#include "tests/support/render_helpers.h"

#ifdef RAYLAB_HAVE_EMBREE
#include "renderers/cpu/embree_accel.h"
#include "renderers/scene/generator.h"
#include "tests/support/bvh_checks.h"
#endif

namespace raylab {
namespace {

#ifdef RAYLAB_HAVE_EMBREE

using testing::bit_differences;
using testing::count_non_finite;
using testing::images_agree;
using testing::render_with;
using testing::scene_path;
using testing::small_settings;

// Against the fp64 reference as every fp32 variant is (testing::expect_matches_reference), or,
// where the fp32 tracer itself is not that close, as close as cpu-bvh is.
void expect_matches_reference(const std::string& label, const Scene& scene, const RenderSettings& s,
                              bool as_close_as_cpu_bvh = false) {
  testing::expect_matches_reference("cpu-embree", "cpu-bvh", label, scene, s, as_close_as_cpu_bvh);
}

TEST(CpuEmbree, IsRegistered) {
  const VariantInfo* info = Registry::instance().find("cpu-embree");
  ASSERT_NE(info, nullptr);
  EXPECT_EQ(info->precision, "fp32");
  EXPECT_EQ(info->device, Device::Cpu);
}

TEST(CpuEmbree, Figure1MatchesReference) {
  expect_matches_reference("paper-figure1", load_scene_file(scene_path("paper-figure1.json")),
                           small_settings(128, 72, 2, 3));
}

TEST(CpuEmbree, BenchmarkSceneMatchesReference) {
  expect_matches_reference("paper-benchmark", load_scene_file(scene_path("paper-benchmark.json")),
                           small_settings(64, 36, 2, 5));
}

// obj-tetra's glass cube stands on the ground sphere: its bottom face at y = 0 and the sphere
// of radius 10000, whose float intersection is good to about 1e-3, within 2e-4 of each other
// under it. Which of the two a ray inside the cube meets first is float rounding, so every fp32
// variant (cpu-omp and cpu-bvh too) speckles there against the fp64 reference, in about 1.5% of
// the pixels: beyond images_agree's tolerance, so cpu-embree is held to cpu-bvh's error.
TEST(CpuEmbree, ObjTetraMatchesReference) {
  expect_matches_reference("obj-tetra", load_scene_file(scene_path("obj-tetra.json")),
                           small_settings(96, 54, 1, 5), true);
}

// No primitives: an empty RTCScene, every pixel the background.
TEST(CpuEmbree, EmptySceneIsBackground) {
  Scene scene = load_scene_file(scene_path("paper-figure1.json"));
  scene.spheres.clear();
  scene.sphere_material.clear();
  scene.triangles.clear();
  scene.triangle_material.clear();
  scene.vertices.clear();
  scene.background = {0.25f, 0.5f, 0.75f};
  const Image image = render_with("cpu-embree", scene, small_settings(32, 18));
  for (const Vec3f& p : image.pixels) {
    ASSERT_EQ(p.x, 0.25f);
    ASSERT_EQ(p.y, 0.5f);
    ASSERT_EQ(p.z, 0.75f);
  }
}

// prepare() builds the RTCScene and times it on its own; the render times are reported, not
// asserted (a shared 2-core machine is noisy).
TEST(CpuEmbree, BuildIsTimedSeparatelyAndSpeedIsReported) {
  const Scene scene = load_scene_file(scene_path("paper-benchmark.json"));
  const RenderSettings s = small_settings(160, 90, 1, 5);
  CpuRenderer<Fp32, CpuThreading::OpenMP, EmbreeAccel> embree("cpu-embree");
  embree.prepare(scene, s);
  EXPECT_GT(embree.accel_build_ms(), 0.0);
  EXPECT_NE(embree.accel().embree.handle(), nullptr);
  CpuRenderer<Fp32, CpuThreading::OpenMP, BvhAccel> bvh("cpu-bvh");
  bvh.prepare(scene, s);
  Image a, b;
  const RenderStats se = embree.render(a);
  const RenderStats sb = bvh.render(b);
  EXPECT_EQ(se.rays, sb.rays);
  std::printf(
      "[cpu-embree] benchmark scene 160x90, 1 spp, depth 5: cpu-bvh %.1f ms (build %.2f ms), "
      "cpu-embree %.1f ms (build %.2f ms)\n",
      sb.render_ms, bvh.accel_build_ms(), se.render_ms, embree.accel_build_ms());
}

TEST(CpuEmbree, ErrorNamesAreEmbrees) {
  EXPECT_STREQ(embree_error_name(RTC_ERROR_INVALID_ARGUMENT), "RTC_ERROR_INVALID_ARGUMENT");
  EXPECT_STREQ(embree_error_name(RTC_ERROR_OUT_OF_MEMORY), "RTC_ERROR_OUT_OF_MEMORY");
}

struct Agreement {
  uint64_t rays = 0, hits = 0, sphere_hits = 0, secondary = 0, inside = 0;
  uint64_t closest_mismatches = 0, contacts = 0, twins = 0, occlusion_mismatches = 0;
  double worst_triangle_t = 0;  // largest |t_embree - t| / max(t, 1) on the same triangle
};

// True when `p` lies on primitive `prim`'s surface up to float rounding: a contact (a face
// resting on the ground sphere, as obj-tetra's cube does, or a ray leaving a mesh through an
// edge), where which surface a ray leaving p meets first, at t ~ 0, is decided by rounding, and
// differently by Embree's triangle test and ours.
bool on_surface(const Scene& scene, uint32_t prim, const Vec3f& p) {
  const float tol = 1e-5f * std::fmax(1.0f, max_abs_component(p));
  if (prim < scene.spheres.size()) {
    const Vec4f& s = scene.spheres[prim];
    return std::fabs(length(p - Vec3f(s.x, s.y, s.z)) - s.w) <= tol + 1e-5f * s.w;
  }
  const Vec3u& t = scene.triangles[prim - scene.spheres.size()];
  const Vec3f a = scene.vertices[t.x], b = scene.vertices[t.y], c = scene.vertices[t.z];
  const Vec3f n = normalize(cross(b - a, c - a));
  return std::fabs(dot(n, p - a)) <= tol;
}

// True when two primitives are one surface written twice: spheres of the same centre and
// radius, or triangles in the same plane (a two-sided face written with both windings, boxes
// sharing a face, a box resting on the floor: scenes/hard/coincident-card.json,
// back-to-back.json). Which of the two a ray meets where they overlap is a tie, which brute
// force breaks towards the lower id and Embree its own way.
bool same_surface(const Scene& scene, uint32_t a, uint32_t b) {
  const uint32_t spheres = uint32_t(scene.spheres.size());
  if ((a < spheres) != (b < spheres)) return false;
  if (a < spheres) {
    const Vec4f &p = scene.spheres[a], &q = scene.spheres[b];
    return p.x == q.x && p.y == q.y && p.z == q.z && p.w == q.w;
  }
  const Vec3u &s = scene.triangles[a - spheres], &t = scene.triangles[b - spheres];
  const Vec3f p0 = scene.vertices[s.x], p1 = scene.vertices[s.y], p2 = scene.vertices[s.z];
  const Vec3d n = normalize(cross(Vec3d(p1) - Vec3d(p0), Vec3d(p2) - Vec3d(p0)));
  for (uint32_t v : {t.x, t.y, t.z}) {
    const Vec3f q = scene.vertices[v];
    if (std::fabs(dot(n, Vec3d(q) - Vec3d(p0))) > 1e-6 * std::fmax(1.0, max_abs_component(q)))
      return false;
  }
  return true;
}

// Closest hits of one ray from both: the same primitive with the same t for a sphere (our own
// test) and a t within Embree's rounding for a triangle (1e-4 relative: its Pluecker test
// rounds otherwise than Woop's, and a grazing ray magnifies both). A different answer is a contact
// when the nearer of the two hits is at t ~ 0 on a surface through the origin (allowed, counted),
// else a mismatch (a ray grazing an edge or a silhouette: allowed when rare).
void compare_hit(const Scene& scene, const Ray<float>& ray, const Hit<float>& want,
                 const Hit<float>& got, Agreement* a) {
  const uint32_t spheres = uint32_t(scene.spheres.size());
  if (got.prim != want.prim && want.found() && got.found() &&
      std::fabs(got.t - want.t) <= 1e-4 * std::fmax(want.t, 1.0f) &&
      same_surface(scene, got.prim, want.prim)) {
    ++a->twins;
    ++a->hits;
    return;
  }
  if (got.prim != want.prim) {
    const Hit<float>& nearer = got.t < want.t ? got : want;
    const float t_small = 1e-4f * std::fmax(1.0f, max_abs_component(ray.origin));
    if (nearer.t <= t_small && on_surface(scene, nearer.prim, ray.origin))
      ++a->contacts;
    else
      ++a->closest_mismatches;
    return;
  }
  if (!want.found()) return;
  ++a->hits;
  if (want.prim < spheres) {
    ++a->sphere_hits;
    EXPECT_EQ(got.t, want.t) << scene.name;
  } else {
    const double scale = std::fmax(want.t, 1.0f);
    EXPECT_NEAR(got.t, want.t, 1e-4 * scale) << scene.name;
    a->worst_triangle_t = std::fmax(a->worst_triangle_t, std::fabs(got.t - want.t) / scale);
  }
}

// A point inside primitive `prim`: the centre of a sphere, a random interior point of a
// triangle (not its box centre, which for a right triangle is on its hypotenuse: an edge).
Vec3f random_target(const Scene& scene, uint32_t prim, std::mt19937& rng) {
  if (prim < scene.spheres.size()) {
    const Vec4f& s = scene.spheres[prim];
    return {s.x, s.y, s.z};
  }
  std::uniform_real_distribution<float> unit(0.05f, 0.95f);
  float u = unit(rng), v = unit(rng);
  if (u + v > 1) {
    u = 1 - u;
    v = 1 - v;
  }
  const Vec3u& t = scene.triangles[prim - scene.spheres.size()];
  const Vec3f a = scene.vertices[t.x], b = scene.vertices[t.y], c = scene.vertices[t.z];
  return a + (b - a) * u + (c - a) * v;
}

// Random rays as tests/support/bvh_checks.h makes them (from around the scene, in random
// directions or at a primitive), then a secondary ray from each hit point with the tracer's
// self-intersection bookkeeping.
void compare_with_brute_force(const Scene& scene, uint32_t ray_count, uint32_t seed, Agreement* a) {
  EmbreeScene embree;
  embree.build(scene);
  SceneView view = scene.view();
  EmbreeAccel::attach(view, embree);
  const SceneView brute = scene.view();
  const uint32_t count = uint32_t(scene.spheres.size() + scene.triangles.size());
  ASSERT_GT(count, 0u);
  const testing::Bounds b = testing::scene_bounds(scene, true);
  const Vec3f lo = b.lo, size = b.hi - b.lo;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> unit(0, 1);
  std::normal_distribution<float> gauss;
  const auto random_dir = [&] { return normalize(Vec3f(gauss(rng), gauss(rng), gauss(rng))); };
  for (uint32_t r = 0; r < ray_count; ++r) {
    Ray<float> ray;
    ray.origin = {lo.x - size.x * 0.25f + unit(rng) * size.x * 1.5f,
                  lo.y - size.y * 0.25f + unit(rng) * size.y * 1.5f,
                  lo.z - size.z * 0.25f + unit(rng) * size.z * 1.5f};
    if (r % 3 == 0) {
      ray.dir = random_dir();
    } else {
      const uint32_t prim = uint32_t(unit(rng) * float(count)) % count;
      Vec3f target = random_target(scene, prim, rng);
      if (prim < scene.spheres.size() && scene.spheres[prim].w > 1000)
        target = {ray.origin.x, scene.spheres[prim].y + scene.spheres[prim].w, ray.origin.z};
      const Vec3f d = target - ray.origin;
      if (dot(d, d) == 0.0f) continue;
      ray.dir = normalize(d);
    }
    ++a->rays;
    const Hit<float> want = BruteForce::closest<Fp32>(brute, ray, 3.0e38f);
    const Hit<float> got = EmbreeAccel::closest<Fp32>(view, ray, 3.0e38f);
    compare_hit(scene, ray, want, got, a);
    const float t_occ = unit(rng) * 2.0f * (want.found() ? want.t : length(size));
    if (EmbreeAccel::occluded<Fp32>(view, ray, t_occ) !=
        BruteForce::occluded<Fp32>(brute, ray, t_occ))
      ++a->occlusion_mismatches;
    if (!want.found()) continue;

    // Leaving the hit point, as the tracer spawns rays (tests/support/bvh_checks.h).
    const Ray<float> next = testing::spawned_ray<Fp32>(brute, ray, want, random_dir());
    if (next.origin_inside) ++a->inside;
    ++a->secondary;
    const Hit<float> want2 = BruteForce::closest<Fp32>(brute, next, 3.0e38f);
    const Hit<float> got2 = EmbreeAccel::closest<Fp32>(view, next, 3.0e38f);
    // The primitive left is hit again only as the far side of a sphere left inwards.
    if (got2.prim == next.origin_prim) {
      EXPECT_TRUE(next.origin_inside)
          << scene.name << " self-hit of " << got2.prim << " at t " << got2.t;
    }
    compare_hit(scene, next, want2, got2, a);
    const float t2 = unit(rng) * 2.0f * (want2.found() ? want2.t : length(size));
    if (EmbreeAccel::occluded<Fp32>(view, next, t2) != BruteForce::occluded<Fp32>(brute, next, t2))
      ++a->occlusion_mismatches;
  }
}

// Mismatches (not contacts) in at most 0.2% of the queries: the share of pixels the image
// tolerance allows to flip.
void expect_rare_mismatches(const std::string& label, const Agreement& a) {
  const uint64_t queries = a.rays + a.secondary;
  std::printf(
      "[EmbreeAccel] %s: %llu rays + %llu secondary (%llu from inside a sphere), %llu hits "
      "(%llu spheres); differ from brute force: %llu closest hits (and %llu at contacts, %llu "
      "on a coincident twin), %llu occlusion answers; triangle t within %.2g relative\n",
      label.c_str(), (unsigned long long)a.rays, (unsigned long long)a.secondary,
      (unsigned long long)a.inside, (unsigned long long)a.hits, (unsigned long long)a.sphere_hits,
      (unsigned long long)a.closest_mismatches, (unsigned long long)a.contacts,
      (unsigned long long)a.twins, (unsigned long long)a.occlusion_mismatches, a.worst_triangle_t);
  EXPECT_GT(a.hits, a.rays / 4) << label;
  EXPECT_LE(a.closest_mismatches, queries / 500) << label;
  EXPECT_LE(a.occlusion_mismatches, queries / 500) << label;
}

TEST(EmbreeAccel, AgreesWithBruteForceOnRandomScenes) {
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    Scene scene = testing::random_scene(200 * seed, 150 * seed, seed + 10);
    scene.name = "random " + std::to_string(seed);
    Agreement a;
    compare_with_brute_force(scene, 4000, seed, &a);
    expect_rare_mismatches(scene.name, a);
    EXPECT_GT(a.inside, 0u);
  }
}

TEST(EmbreeAccel, AgreesWithBruteForceOnFileScenes) {
  for (const Scene& scene : testing::file_scenes()) {
    SCOPED_TRACE(scene.name);
    Agreement a;
    compare_with_brute_force(scene, 2000, 3, &a);
    expect_rare_mismatches(scene.name, a);
  }
}

// Rays through the interior edges and vertices of scenes/hard/shared-edges.json's jittered grid,
// from the camera and from a few other points. intersect.h's watertight test hits one of the
// triangles that share the edge or vertex, never none. Embree's robust mode (not proven
// watertight: Embree issue #387) holds through every edge here but lets a few rays through a
// vertex shared by six triangles slip (5 of 900 on Embree 3.13.5): reported, and bounded at 2%
// of the vertex rays. Without RTC_SCENE_FLAG_ROBUST, 220 of the 2944 edge rays and 167 vertex
// rays slip, yet the image leak test of hard_cases_test.cpp passes (pixel rays seldom pass
// within rounding of an edge): this test is the one that needs the flag.
TEST(EmbreeAccel, RaysThroughSharedEdgesAndVerticesHitTheMesh) {
  const Scene scene = load_scene_file(scene_path("hard/shared-edges.json"));
  EmbreeScene embree;
  embree.build(scene);
  SceneView view = scene.view();
  EmbreeAccel::attach(view, embree);
  std::map<std::pair<uint32_t, uint32_t>, uint32_t> edge_uses;
  for (const Vec3u& t : scene.triangles)
    for (const auto& [a, b] : {std::pair{t.x, t.y}, std::pair{t.y, t.z}, std::pair{t.z, t.x}})
      ++edge_uses[{std::min(a, b), std::max(a, b)}];
  std::set<uint32_t> boundary;
  std::vector<Vec3f> edges, vertices;
  for (const auto& [edge, uses] : edge_uses) {
    if (uses == 1) {
      boundary.insert(edge.first);
      boundary.insert(edge.second);
    } else {
      edges.push_back((scene.vertices[edge.first] + scene.vertices[edge.second]) * 0.5f);
    }
  }
  for (uint32_t v = 0; v < scene.vertices.size(); ++v)
    if (!boundary.count(v)) vertices.push_back(scene.vertices[v]);
  ASSERT_EQ(edges.size(), 736u);  // 16 x 15 x 2 grid lines and 256 diagonals
  ASSERT_EQ(vertices.size(), 225u);
  const Vec3f origins[] = {
      scene.camera.position, {0.5f, -0.3f, -1.5f}, {-2, 1.5f, -1}, {1, -2, -2}};
  struct Count {
    uint64_t rays = 0, misses = 0, brute_misses = 0;
  };
  const auto shoot = [&](const std::vector<Vec3f>& targets) {
    Count c;
    for (const Vec3f& o : origins)
      for (const Vec3f& target : targets) {
        Ray<float> ray;
        ray.origin = o;
        ray.dir = normalize(target - o);
        ++c.rays;
        if (!EmbreeAccel::closest<Fp32>(view, ray, 3e38f).found()) ++c.misses;
        if (!BruteForce::closest<Fp32>(scene.view(), ray, 3e38f).found()) ++c.brute_misses;
      }
    return c;
  };
  const Count e = shoot(edges), v = shoot(vertices);
  std::printf(
      "[EmbreeAccel] shared-edges: %llu rays through edges, %llu misses (brute force %llu); "
      "%llu through vertices, %llu misses (brute force %llu)\n",
      (unsigned long long)e.rays, (unsigned long long)e.misses, (unsigned long long)e.brute_misses,
      (unsigned long long)v.rays, (unsigned long long)v.misses, (unsigned long long)v.brute_misses);
  EXPECT_EQ(e.brute_misses, 0u);
  EXPECT_EQ(v.brute_misses, 0u);
  EXPECT_EQ(e.misses, 0u);
  EXPECT_LE(v.misses, v.rays / 50);
}

TEST(EmbreeAccel, FallsBackToBruteForceWithoutAScene) {
  const Scene scene = generate_paper_scene(50, 2);
  const SceneView view = scene.view();  // no RTCScene attached
  Ray<float> ray;
  ray.origin = {0, 20, -20};
  ray.dir = normalize(Vec3f(0, -0.5f, 1));
  const Hit<float> a = EmbreeAccel::closest<Fp32>(view, ray, 3e38f);
  const Hit<float> b = BruteForce::closest<Fp32>(view, ray, 3e38f);
  EXPECT_EQ(a.prim, b.prim);
  EXPECT_EQ(a.t, b.t);
}

#else

TEST(CpuEmbree, NotBuilt) {
  EXPECT_EQ(Registry::instance().find("cpu-embree"), nullptr);
  GTEST_SKIP() << "built without Embree (libembree-dev, scripts/install-deps.sh): no cpu-embree";
}

#endif

}  // namespace
}  // namespace raylab
