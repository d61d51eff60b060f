// The 4-wide BVH (renderers/cpu/bvh4.h, bvh4_build.h): the collapse's invariants, the SSE box
// test against bvh.h's scalar one lane by lane, and Bvh4Accel giving BruteForce's closest hit
// (t and primitive, exactly) and occlusion answer, on random rays and on the hard ones: rays
// from inside spheres, grazing spheres and boxes, along the axes, tied in t, far from the
// origin, and through flat boxes.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "renderers/core/bvh4_lane.h"
#include "renderers/cpu/bvh4.h"
#include "renderers/cpu/bvh4_build.h"
#include "renderers/scene/generator.h"
#include "tests/support/bvh_checks.h"

namespace raylab {
namespace {

using testing::Counts;
using testing::exact_box;
using testing::file_scenes;
using testing::random_scene;

SceneView view_with(const Scene& scene, const Bvh4View& tree) {
  SceneView view = scene.view();
  view.host_accel = &tree;
  return view;
}

// The view Bvh4LaneAccel (the GPU's traversal of the 4-wide tree) reads: the binary tree's
// primitive list, which the collapse keeps, and the 4-wide nodes.
SceneView lane_view(const Scene& scene, const Bvh& binary, const Bvh4& tree) {
  SceneView view = scene.view();
  attach_bvh(view, binary.view());
  view.bvh4_nodes = tree.nodes.data();
  view.bvh4_node_count = uint32_t(tree.nodes.size());
  return view;
}

// Every binary leaf once, as one child reference of the wide tree; every child box inside its
// parent's; 1..W children a node; every node reachable once; depth within the stack's bound.
template <typename Node>
void check_wide(const Scene& scene, const Bvh& binary, const std::vector<Node>& nodes,
                const std::vector<uint32_t>& prims, uint32_t depth, uint32_t leaf_count);

void check_invariants(const Scene& scene, const Bvh& binary, const Bvh4& tree) {
  check_wide(scene, binary, tree.nodes, tree.prims, tree.depth, tree.leaf_count);
  if (!tree.nodes8.empty()) {
    SCOPED_TRACE("8-wide");
    check_wide(scene, binary, tree.nodes8, tree.prims, tree.depth8, binary.leaf_count);
  }
}

template <typename Node>
void check_wide(const Scene& scene, const Bvh& binary, const std::vector<Node>& nodes,
                const std::vector<uint32_t>& prims, uint32_t depth, uint32_t leaf_count) {
  constexpr uint32_t W = Node::kWidth;
  const uint32_t count = uint32_t(scene.spheres.size() + scene.triangles.size());
  ASSERT_EQ(prims, binary.prims);
  if (count == 0) {
    EXPECT_TRUE(nodes.empty());
    return;
  }
  ASSERT_FALSE(nodes.empty());
  std::vector<uint32_t> seen(count, 0), visits(nodes.size(), 0);
  struct Item {
    uint32_t node, depth;
  };
  std::vector<Item> stack{{0, 0}};
  uint32_t leaves = 0, max_depth = 0;
  while (!stack.empty()) {
    const Item it = stack.back();
    stack.pop_back();
    ASSERT_LT(it.node, nodes.size());
    ++visits[it.node];
    const Node& n = nodes[it.node];
    ASSERT_NE(n.mask, 0u) << "node " << it.node;
    ASSERT_EQ(n.mask & ~((1u << W) - 1), 0u);
    // Slots in use come first.
    EXPECT_EQ(n.mask & (n.mask + 1), 0u) << "node " << it.node;
    for (uint32_t k = 0; k < W; ++k) {
      if (!(n.mask & (1u << k))) continue;
      const Vec3f lo{n.bounds[0][k], n.bounds[2][k], n.bounds[4][k]};
      const Vec3f hi{n.bounds[1][k], n.bounds[3][k], n.bounds[5][k]};
      EXPECT_TRUE(lo.x <= hi.x && lo.y <= hi.y && lo.z <= hi.z);
      EXPECT_TRUE(testing::box_inside(lo, hi, binary.nodes[0].lo, binary.nodes[0].hi));
      const uint32_t ref = n.child[k];
      if (!bvh4_is_leaf(ref)) {
        ASSERT_LT(ref, nodes.size());
        const Node& c = nodes[ref];
        for (uint32_t j = 0; j < W; ++j) {
          if (!(c.mask & (1u << j))) continue;
          EXPECT_TRUE(testing::box_inside({c.bounds[0][j], c.bounds[2][j], c.bounds[4][j]},
                                          {c.bounds[1][j], c.bounds[3][j], c.bounds[5][j]}, lo, hi))
              << "child " << j << " of node " << ref;
        }
        stack.push_back({ref, it.depth + 1});
        continue;
      }
      ++leaves;
      max_depth = std::max(max_depth, it.depth + 1);
      const uint32_t first = bvh4_leaf_first(ref), c = bvh4_leaf_count(ref);
      ASSERT_GE(c, 1u);
      ASSERT_LE(c, 4u);
      ASSERT_LE(uint64_t(first) + c, prims.size());
      for (uint32_t i = first; i < first + c; ++i) {
        const uint32_t prim = prims[i];
        ASSERT_LT(prim, count);
        ++seen[prim];
        Vec3f plo, phi;
        primitive_box(scene, prim, &plo, &phi);
        EXPECT_TRUE(testing::box_inside(plo, phi, lo, hi)) << "primitive " << prim;
      }
    }
  }
  for (uint32_t p = 0; p < count; ++p) ASSERT_EQ(seen[p], 1u) << "primitive " << p;
  for (size_t i = 0; i < visits.size(); ++i) ASSERT_EQ(visits[i], 1u) << "node " << i;
  EXPECT_EQ(leaves, binary.leaf_count);
  EXPECT_EQ(leaves, leaf_count);
  EXPECT_EQ(max_depth, depth);
  EXPECT_LE(depth, binary.depth + 1);  // a leaf root is the wide root's only child
  EXPECT_LE(depth, kBvhMaxDepth);
  // One wide node per binary interior node at most (a leaf root still takes one).
  EXPECT_LE(nodes.size(), std::max<size_t>(1, (binary.nodes.size() - 1) / 2));
}

// The widths this CPU runs: 4 always, 8 where it has AVX2 (otherwise the 8-wide tests say so).
std::vector<bool> widths() {
  if (cpu_has_avx2()) return {false, true};
  std::printf("[ bvh4     ] no AVX2 on this CPU: the 8-wide traversal is not tested\n");
  return {false};
}

// The 4-wide tree, and the 8-wide one where it runs, each against BruteForce.
template <typename P>
void compare(const Scene& scene, uint32_t rays, uint32_t seed, Counts<P>* counts) {
  const Bvh binary = build_bvh(scene);
  for (const bool eight : widths()) {
    SCOPED_TRACE(eight ? "8-wide" : "4-wide");
    const Bvh4 tree = collapse_bvh4(binary, eight);
    check_invariants(scene, binary, tree);
    Bvh4View v = tree.view();
    ASSERT_EQ(v.nodes8 != nullptr, eight);
    testing::compare_accel_on_view<P, Bvh4Accel>(scene, view_with(scene, v), rays, seed, counts);
    if (!eight) {
      SCOPED_TRACE("4-wide, one lane a ray (Bvh4LaneAccel)");
      Counts<P> lane;
      testing::compare_accel_on_view<P, Bvh4LaneAccel>(scene, lane_view(scene, binary, tree), rays,
                                                       seed, &lane);
      EXPECT_EQ(lane.rays > 0, !tree.nodes.empty());  // it ran, over the wide tree
    }
  }
}

// The SSE test of four boxes (and the AVX2 test of eight) computes bvh.h's scalar test lane by
// lane: the same answer and the same entry t, on random boxes and rays, with zero direction
// components, boxes behind, around and far from the origin, flat boxes, and limits that cut them.
template <typename WideRay>
void expect_lanes_are_the_scalar_test() {
  using Node = typename WideRay::Node;
  constexpr uint32_t W = Node::kWidth;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-1, 1), size(0, 3);
  std::uniform_int_distribution<int> pick(0, 9);
  uint64_t accepted = 0, rejected = 0;
  for (int trial = 0; trial < 200000; ++trial) {
    const float scale = trial % 3 == 0 ? 1e5f : (trial % 3 == 1 ? 10.0f : 1e-3f);
    Ray<float> ray;
    ray.origin = {u(rng) * scale, u(rng) * scale, u(rng) * scale};
    Vec3f d{u(rng), u(rng), u(rng)};
    // Zero components: along an axis or in an axis plane.
    if (pick(rng) == 0) d.x = 0;
    if (pick(rng) == 0) d.y = 0;
    if (pick(rng) == 0) d.z = 0;
    if (d.x == 0 && d.y == 0 && d.z == 0) d.z = -1;
    ray.dir = normalize(d);
    Node node;
    BvhNode boxes[W];
    for (uint32_t k = 0; k < W; ++k) {
      Vec3f lo{u(rng) * scale, u(rng) * scale, u(rng) * scale};
      Vec3f ext{size(rng) * scale * 0.3f, size(rng) * scale * 0.3f, size(rng) * scale * 0.3f};
      if (pick(rng) == 0) ext.y = 0;                     // flat
      if (pick(rng) == 0) lo = ray.origin - ext * 0.5f;  // around the origin
      if (pick(rng) == 0) {  // on the ray, so the test decides at the margin
        const float t = u(rng) * scale;
        lo = ray.origin + ray.dir * t;
        ext = {0, 0, 0};
      }
      boxes[k].lo = lo;
      boxes[k].hi = lo + ext;
      node.bounds[0][k] = boxes[k].lo.x;
      node.bounds[1][k] = boxes[k].hi.x;
      node.bounds[2][k] = boxes[k].lo.y;
      node.bounds[3][k] = boxes[k].hi.y;
      node.bounds[4][k] = boxes[k].lo.z;
      node.bounds[5][k] = boxes[k].hi.z;
      node.child[k] = k;
    }
    node.mask = (1u << W) - 1;
    const float limit = pick(rng) == 0 ? 3.0e38f : std::abs(u(rng)) * scale * 2;
    const BvhRay<float> scalar(ray);
    WideRay wide(ray);
    alignas(32) float entries[W];
    const uint32_t mask = wide.hits(node, limit, entries);
    for (uint32_t k = 0; k < W; ++k) {
      float entry = std::numeric_limits<float>::quiet_NaN();
      const bool want = scalar.hits(boxes[k], limit, &entry);
      ASSERT_EQ(bool(mask & (1u << k)), want) << "trial " << trial << " box " << k;
      if (want) {
        ASSERT_EQ(entries[k], entry) << "trial " << trial << " box " << k;
        ++accepted;
      } else {
        ++rejected;
      }
    }
  }
  EXPECT_GT(accepted, 10000u);
  EXPECT_GT(rejected, 10000u);
}

TEST(Bvh4Ray, BoxTestIsTheScalarTestLaneByLane) {
  expect_lanes_are_the_scalar_test<Bvh4Ray>();
}

TEST(Bvh8Ray, BoxTestIsTheScalarTestLaneByLane) {
  if (!cpu_has_avx2()) GTEST_SKIP() << "no AVX2 on this CPU";
  expect_lanes_are_the_scalar_test<Bvh8Ray>();
}

TEST(Bvh4Ray, UnusedSlotsAndNaNs) {
  Ray<float> ray;
  ray.origin = {0, 0, 0};
  ray.dir = {0, 0, 1};
  Bvh4Ray wide(ray);
  Bvh4Node node;
  const float inf = std::numeric_limits<float>::infinity();
  for (uint32_t k = 0; k < 4; ++k)
    for (uint32_t a = 0; a < 3; ++a) {
      node.bounds[2 * a][k] = -1;
      node.bounds[2 * a + 1][k] = 1;
    }
  node.bounds[4][2] = -inf;  // an unbounded slab: inf - inf in the widening, a NaN that accepts
  node.bounds[5][2] = inf;
  alignas(16) float entries[4];
  node.mask = 0xf;
  EXPECT_EQ(wide.hits(node, 10, entries), 0xfu);
  node.mask = 0x5;  // slots 1 and 3 unused: never reported, whatever their box
  EXPECT_EQ(wide.hits(node, 10, entries), 0x5u);
  // Behind the ray, and beyond the limit.
  node.mask = 0xf;
  node.bounds[4][0] = -3;
  node.bounds[5][0] = -2;
  node.bounds[4][1] = 20;
  node.bounds[5][1] = 21;
  EXPECT_EQ(wide.hits(node, 10, entries), 0xcu);
}

// The 8-wide tree on a small scene whose root is full, many rays: its AVX2 traversal against
// BruteForce (the box test's lanes are the 4-wide test's operations, see bvh4.h; the random
// and hard-ray tests below run both widths).
TEST(Bvh8, SmallSceneManyRays) {
  if (!cpu_has_avx2()) GTEST_SKIP() << "no AVX2 on this CPU";
  Scene scene;
  scene.add_material(Material{});
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1, 1);
  for (int i = 0; i < 64; ++i)
    scene.add_sphere({u(rng) * 4, u(rng) * 4, u(rng) * 4}, 0.05f + 0.5f * std::abs(u(rng)), 0);
  const Bvh binary = build_bvh(scene);
  const Bvh4 tree = collapse_bvh4(binary, true);
  check_invariants(scene, binary, tree);
  EXPECT_LT(tree.nodes8.size(), tree.nodes.size());
  EXPECT_LE(tree.depth8, tree.depth);
  Counts<Fp32> c;
  const Bvh4View v = tree.view();
  testing::compare_accel_on_view<Fp32, Bvh4Accel>(scene, view_with(scene, v), 20000, 5, &c);
  EXPECT_GT(c.hits, 1000u);
}

TEST(Bvh4Build, InvariantsOnRandomFileAndDegenerateScenes) {
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const Scene scene = random_scene(300 * seed, 200 * seed, seed);
    const Bvh binary = build_bvh(scene);
    check_invariants(scene, binary, collapse_bvh4(binary, true));
  }
  for (const Scene& scene : file_scenes()) {
    SCOPED_TRACE(scene.name);
    const Bvh binary = build_bvh(scene);
    check_invariants(scene, binary, collapse_bvh4(binary, true));
  }
  Scene empty;
  const Bvh4 none = build_bvh4(empty);
  EXPECT_TRUE(none.nodes.empty());
  Scene one;
  one.add_material(Material{});
  one.add_sphere({0, 0, 0}, 1, 0);
  const Bvh one_binary = build_bvh(one);
  const Bvh4 one_tree = collapse_bvh4(one_binary);
  check_invariants(one, one_binary, one_tree);
  ASSERT_EQ(one_tree.nodes.size(), 1u);
  EXPECT_EQ(one_tree.nodes[0].mask, 1u);  // the leaf root as the only child
}

TEST(Bvh4Build, PaperBenchmarkTreeIsAboutAQuarterOfTheBinaryOne) {
  const Scene scene = generate_paper_scene(1000, 1);
  const Bvh binary = build_bvh(scene);
  const Bvh4 tree = collapse_bvh4(binary, true);
  check_invariants(scene, binary, tree);
  std::printf(
      "[ bvh4     ] paper benchmark: %zu binary nodes (depth %u), %zu 4-wide (depth %u), %zu "
      "8-wide (depth %u), both collapses %.3f ms\n",
      binary.nodes.size(), binary.depth, tree.nodes.size(), tree.depth, tree.nodes8.size(),
      tree.depth8, tree.collapse_ms);
  EXPECT_LT(tree.nodes8.size(), tree.nodes.size());
  EXPECT_LT(tree.nodes.size(), binary.nodes.size() / 3);
}

TEST(Bvh4Build, RefusesATreeDeeperThanTheStack) {
  Bvh deep;
  deep.nodes.resize(1);
  deep.nodes[0].count = 1;
  deep.prims = {0};
  deep.depth = kBvhMaxDepth + 1;
  EXPECT_THROW(collapse_bvh4(deep), std::invalid_argument);
  deep.depth = 0;
  deep.nodes[0].count = kBvh4MaxLeafCount + 1;
  EXPECT_THROW(collapse_bvh4(deep), std::invalid_argument);
}

TEST(Bvh4Accel, ClosestAndOccludedEqualBruteForceOnRandomScenes) {
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const Scene scene = random_scene(200 * seed, 150 * seed, seed + 10);
    Counts<Fp32> c;
    compare<Fp32>(scene, 6000, seed, &c);
    EXPECT_GT(c.hits, c.rays / 3);
    EXPECT_GT(c.occluded, 0u);
    std::printf("[ bvh4     ] seed %u: %llu rays (%llu hits, %llu secondary, %llu occluded)\n",
                seed, (unsigned long long)c.rays, (unsigned long long)c.hits,
                (unsigned long long)c.self_rays, (unsigned long long)c.occluded);
  }
}

TEST(Bvh4Accel, ClosestAndOccludedEqualBruteForceOnFileScenes) {
  for (const Scene& scene : file_scenes()) {
    SCOPED_TRACE(scene.name);
    Counts<Fp32> c;
    compare<Fp32>(scene, 2000, 3, &c);
  }
  Counts<Fp32> c;
  compare<Fp32>(generate_paper_scene(1000, 1), 8000, 6, &c);
}

// Far from the origin: float spacing there is large against the primitives, so the margins
// matter.
TEST(Bvh4Accel, ExactFarFromTheOrigin) {
  for (const float offset : {1e4f, 3e5f}) {
    Scene scene = random_scene(300, 200, 5);
    for (Vec4f& s : scene.spheres) {
      s.x += offset;
      s.y -= offset;
      s.z += 0.5f * offset;
    }
    for (Vec3f& v : scene.vertices) v = v + Vec3f(offset, -offset, 0.5f * offset);
    scene.name = "offset " + std::to_string(offset);
    Counts<Fp32> c;
    compare<Fp32>(scene, 4000, 8, &c);
    EXPECT_GT(c.hits, 0u);
  }
}

// Coincident t: copies of the same sphere and of the same triangle, so BruteForce's answer is
// the lowest id among equal t, which the traversal must keep whatever order it visits them in.
// And a skewed chain that the depth limit cuts.
TEST(Bvh4Accel, TiesGoToTheLowestIdAndDeepTreesStayExact) {
  Scene copies;
  copies.add_material(Material{});
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> pos(-5, 5);
  for (int i = 0; i < 60; ++i) {
    const Vec3f c{pos(rng), pos(rng), pos(rng)};
    for (int k = 0; k < 7; ++k) copies.add_sphere(c, 0.7f, 0);  // 7 coincident spheres
  }
  for (int i = 0; i < 40; ++i) {
    const Vec3f c{pos(rng), pos(rng), pos(rng)};
    const uint32_t a = copies.add_vertex(c), b = copies.add_vertex(c + Vec3f(1, 0, 0)),
                   d = copies.add_vertex(c + Vec3f(0, 1, 0.3f));
    for (int k = 0; k < 5; ++k) copies.add_triangle(a, b, d, 0);
  }
  copies.name = "coincident copies";
  Counts<Fp32> c;
  compare<Fp32>(copies, 6000, 9, &c);
  EXPECT_GT(c.hits, c.rays / 10);

  const Scene chain = testing::sphere_chain();
  Counts<Fp32> c2;
  compare<Fp32>(chain, 3000, 5, &c2);
}

void hard_rays(const Scene& scene, const Bvh& binary, bool eight);

// Rays chosen to be hard: tangent to a sphere (grazing), from points inside spheres (as a
// refracted ray travels), along the axes (zero direction components: the safe inverse), and
// through the corners of the tree's own boxes, where the box test decides at its margin. Also
// flat boxes: triangles in the axis planes.
TEST(Bvh4Accel, ExactOnGrazingInsideAxisAndCornerRays) {
  Scene scene = random_scene(400, 150, 17);
  const uint32_t base = uint32_t(scene.vertices.size());
  for (int i = 0; i < 30; ++i) {  // axis-plane triangles: boxes of zero thickness before padding
    const float z = float(i % 10) - 5;
    scene.add_vertex({float(i) * 0.3f - 4, -2, z});
    scene.add_vertex({float(i) * 0.3f - 3, -2, z});
    scene.add_vertex({float(i) * 0.3f - 4, -1, z});
  }
  for (uint32_t i = 0; i < 30; ++i)
    scene.add_triangle(base + 3 * i, base + 3 * i + 1, base + 3 * i + 2, 0);
  const Bvh binary = build_bvh(scene);
  for (const bool eight : widths()) {
    SCOPED_TRACE(eight ? "8-wide" : "4-wide");
    hard_rays(scene, binary, eight);
  }
}

void hard_rays(const Scene& scene, const Bvh& binary, bool eight) {
  const Bvh4 tree = collapse_bvh4(binary, eight);
  check_invariants(scene, binary, tree);
  const Bvh4View v = tree.view();
  const SceneView view = view_with(scene, v);
  const SceneView lane = lane_view(scene, binary, tree);
  const SceneView brute = scene.view();
  std::mt19937 rng(23);
  std::uniform_real_distribution<float> u(-1, 1);
  std::uniform_int_distribution<uint32_t> sphere_of(1, uint32_t(scene.spheres.size()) - 1);
  std::uniform_int_distribution<uint32_t> node_of(0, uint32_t(tree.nodes.size()) - 1);
  const auto random_dir = [&] { return normalize(Vec3f(u(rng), u(rng), u(rng))); };
  uint64_t rays = 0, hits = 0;
  const auto check = [&](const Ray<float>& ray, const char* kind, int i) {
    const Hit<float> want = BruteForce::closest<Fp32>(brute, ray, 3.0e38f);
    const Hit<float> got = Bvh4Accel::closest<Fp32>(view, ray, 3.0e38f);
    ASSERT_EQ(got.prim, want.prim) << kind << " ray " << i;
    ASSERT_EQ(got.t, want.t) << kind << " ray " << i;
    const Hit<float> got_lane = Bvh4LaneAccel::closest<Fp32>(lane, ray, 3.0e38f);
    ASSERT_EQ(got_lane.prim, want.prim) << kind << " ray " << i << " (one lane a ray)";
    ASSERT_EQ(got_lane.t, want.t) << kind << " ray " << i << " (one lane a ray)";
    for (const float f : {0.5f, 1.0f, 1.0001f}) {
      const float t = want.found() ? want.t * f : 50.0f * f;
      const bool occluded = BruteForce::occluded<Fp32>(brute, ray, t);
      ASSERT_EQ(Bvh4Accel::occluded<Fp32>(view, ray, t), occluded)
          << kind << " ray " << i << " up to " << t;
      ASSERT_EQ(Bvh4LaneAccel::occluded<Fp32>(lane, ray, t), occluded)
          << kind << " ray " << i << " up to " << t << " (one lane a ray)";
    }
    ++rays;
    if (want.found()) ++hits;
  };
  for (int i = 0; i < 3000; ++i) {
    const uint32_t s = sphere_of(rng);
    const Vec4f sp = scene.spheres[s];
    const Vec3f c{sp.x, sp.y, sp.z};
    // Grazing: through a point of the sphere's surface, perpendicular to its normal there.
    const Vec3f n = random_dir();
    Vec3f side = cross(n, random_dir());
    if (dot(side, side) == 0) continue;
    side = normalize(side);
    const Vec3f touch = c + n * sp.w;
    Ray<float> graze;
    graze.origin = touch - side * (5.0f + 10.0f * std::abs(u(rng)));
    graze.dir = side;
    check(graze, "grazing", i);
    // From inside the sphere, leaving it as a refracted ray would (its own far root only).
    Ray<float> inside;
    inside.origin = c + random_dir() * (sp.w * 0.5f * std::abs(u(rng)));
    inside.dir = random_dir();
    check(inside, "inside", i);
    inside.origin_prim = s;
    inside.origin_inside = true;
    inside.origin = touch;
    inside.dir = normalize(-n + random_dir() * 0.5f);
    if (dot(inside.dir, n) < 0) check(inside, "leaving-inward", i);
    // Along an axis.
    Ray<float> axis;
    axis.origin = {u(rng) * 12, u(rng) * 12, u(rng) * 12};
    const int a = i % 3;
    axis.dir = {a == 0 ? (i % 2 ? 1.f : -1.f) : 0.f, a == 1 ? (i % 2 ? 1.f : -1.f) : 0.f,
                a == 2 ? (i % 2 ? 1.f : -1.f) : 0.f};
    check(axis, "axis", i);
    // At a corner of one of the tree's child boxes.
    const Bvh4Node& node = tree.nodes[node_of(rng)];
    const uint32_t k = uint32_t(__builtin_ctz(node.mask));
    const Vec3f corner{node.bounds[(i & 1) ? 1 : 0][k], node.bounds[(i & 2) ? 3 : 2][k],
                       node.bounds[(i & 4) ? 5 : 4][k]};
    Ray<float> edge;
    edge.origin = corner + random_dir() * 20.0f;
    const Vec3f d = corner - edge.origin;
    if (dot(d, d) == 0) continue;
    edge.dir = normalize(d);
    check(edge, "corner", i);
  }
  std::printf("[ bvh4     ] hard rays: %llu (%llu hits)\n", (unsigned long long)rays,
              (unsigned long long)hits);
  EXPECT_GT(hits, rays / 4);
}

TEST(Bvh4Accel, NoTreeFallsBackToBruteForce) {
  const Scene scene = random_scene(50, 20, 9);
  const SceneView view = scene.view();  // nothing attached
  Ray<float> ray;
  ray.origin = {0, 0, -30};
  ray.dir = {0, 0, 1};
  const Hit<float> a = Bvh4Accel::closest<Fp32>(view, ray, 3e38f);
  const Hit<float> b = BruteForce::closest<Fp32>(view, ray, 3e38f);
  EXPECT_EQ(a.prim, b.prim);
  EXPECT_EQ(a.t, b.t);
  const Bvh4 empty;
  const Bvh4View v = empty.view();
  const SceneView with_empty = view_with(scene, v);
  EXPECT_EQ(Bvh4Accel::closest<Fp32>(with_empty, ray, 3e38f).prim, b.prim);
}

}  // namespace
}  // namespace raylab
