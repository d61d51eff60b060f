// The LBVH build (renderers/core/lbvh.h, renderers/scene/lbvh_build.h): its host/device steps
// on known answers, the tree's invariants (every primitive in one leaf, boxes containing their
// children and primitives, every node reachable once, depth within the stack) in BvhNode layout,
// and BvhAccel over it giving BruteForce's hits exactly, from 1 primitive to 100k.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "renderers/core/lbvh.h"
#include "renderers/scene/bvh_build.h"
#include "renderers/scene/generator.h"
#include "renderers/scene/lbvh_build.h"
#include "tests/support/bvh_checks.h"

namespace raylab {
namespace {

using testing::check_invariants;
using testing::compare_accels;
using testing::Counts;
using testing::file_scenes;
using testing::random_scene;

// The LBVH of `scene`, checked (leaves of one primitive unless the depth limit collapsed some),
// then BvhAccel over it against BruteForce.
template <typename P>
void compare_lbvh(const Scene& scene, uint32_t ray_count, uint32_t seed, Counts<P>* counts) {
  LbvhBuildInfo info;
  const Bvh bvh = build_lbvh(scene, &info);
  const uint32_t n = uint32_t(scene.spheres.size() + scene.triangles.size());
  check_invariants(scene, bvh, info.collapsed ? n : 1);
  compare_accels<P>(scene, bvh, ray_count, seed, counts);
}

TEST(LbvhSteps, MortonCodes) {
  EXPECT_EQ(lbvh_spread_bits(0), 0u);
  EXPECT_EQ(lbvh_spread_bits(1), 1u);
  EXPECT_EQ(lbvh_spread_bits(0b11), 0b1001u);
  EXPECT_EQ(lbvh_spread_bits(0x3ff), 0x09249249u);
  EXPECT_EQ(lbvh_spread_bits(0x7ff), 0x09249249u);                // 10 bits only
  const Vec3f lo(-1, 0, 10), scale(1024.0f / 2, 1024.0f / 4, 0);  // z flat
  EXPECT_EQ(lbvh_morton30({-1, 0, 10}, lo, scale), 0u);
  // The far corner: every x and y bit set, z flat (0).
  EXPECT_EQ(lbvh_morton30({1, 4, 10}, lo, scale), 0x09249249u << 2 | 0x09249249u << 1);
  // x is the most significant of each three bits: the top cell in x alone beats all of y.
  EXPECT_GT(lbvh_morton30({0.0f, 0, 10}, lo, scale), lbvh_morton30({-0.01f, 4, 10}, lo, scale));
  EXPECT_EQ(lbvh_cell(-5.0f, 0.0f, 1.0f), 0u);  // below the bounds: clamped
  EXPECT_EQ(lbvh_cell(5000.0f, 0.0f, 1.0f), 1023u);
  EXPECT_EQ(lbvh_cell(std::nanf(""), 0.0f, 1.0f), 0u);
  EXPECT_EQ(lbvh_cell(511.5f, 0.0f, 1.0f), 511u);
}

// Karras's Figure 3: eight 5-bit keys (here in the low bits of 32: every prefix 27 longer).
TEST(LbvhSteps, InternalNodesOfKarrasFigure) {
  const uint32_t codes[8] = {0b00001, 0b00010, 0b00100, 0b00101,
                             0b10011, 0b11000, 0b11001, 0b11110};
  const LbvhRange want[7] = {{0, 7, 3}, {0, 1, 0}, {2, 3, 2}, {0, 3, 1},
                             {4, 7, 4}, {5, 7, 6}, {5, 6, 5}};
  for (uint32_t i = 0; i < 7; ++i) {
    const LbvhRange r = lbvh_internal_node(codes, 8, i);
    EXPECT_EQ(r.first, want[i].first) << "node " << i;
    EXPECT_EQ(r.last, want[i].last) << "node " << i;
    EXPECT_EQ(r.split, want[i].split) << "node " << i;
  }
  EXPECT_EQ(lbvh_delta(codes, 8, 0, 1), 32 - 2);
  EXPECT_EQ(lbvh_delta(codes, 8, 0, -1), -1);
  EXPECT_EQ(lbvh_delta(codes, 8, 7, 8), -1);
}

// Equal codes: the positions break the tie, so the tree is the radix tree of the positions.
TEST(LbvhSteps, DuplicateCodesSplitByPosition) {
  const uint32_t same[4] = {5, 5, 5, 5};
  EXPECT_EQ(lbvh_delta(same, 4, 1, 2), 32 + 30);  // 01 ^ 10: 30 leading zeros
  EXPECT_EQ(lbvh_delta(same, 4, 0, 3), 32 + 30);
  const LbvhRange root = lbvh_internal_node(same, 4, 0);
  EXPECT_EQ(root.first, 0u);
  EXPECT_EQ(root.last, 3u);
  EXPECT_EQ(root.split, 1u);  // 00 01 | 10 11
}

// Every internal node once, every slot 1..2n-2 written once as some node's child, on random and
// clustered codes; the layout's slot rule puts each internal node where its parent points.
TEST(LbvhSteps, SlotsCoverTheNodeArrayOnce) {
  std::mt19937 rng(3);
  for (const uint32_t n : {2u, 3u, 5u, 64u, 1000u}) {
    std::vector<uint32_t> codes(n);
    for (uint32_t& c : codes) c = rng() % (n / 2 + 1) & 0x3fffffffu;  // many duplicates
    std::sort(codes.begin(), codes.end());
    std::vector<uint32_t> prims(n), written(2 * n - 1, 0), child_of(2 * n - 1, 0);
    std::iota(prims.begin(), prims.end(), 0u);
    std::vector<Vec3f> lo(n, Vec3f(0)), hi(n, Vec3f(1));
    std::vector<BvhNode> nodes(2 * n - 1);
    std::vector<uint32_t> parents(2 * n - 1, ~0u);
    for (uint32_t i = 0; i + 1 < n; ++i) {
      const LbvhRange r = lbvh_internal_node(codes.data(), n, i);
      ASSERT_LT(r.first, r.last);
      ASSERT_GE(r.split, r.first);
      ASSERT_LT(r.split, r.last);
      ++written[lbvh_slot(i, r)];
      ++child_of[2 * r.split + 1];
      ++child_of[2 * r.split + 2];
      lbvh_write_node(i, r, prims.data(), lo.data(), hi.data(), nodes.data(), parents.data());
    }
    for (uint32_t s = 0; s < 2 * n - 1; ++s) {
      EXPECT_EQ(child_of[s], s == 0 ? 0u : 1u) << "n " << n << " slot " << s;
      // Each slot holds an internal node (written by itself) or a leaf (by its parent).
      EXPECT_EQ(written[s] + (nodes[s].count > 0 ? 1u : 0u), 1u) << "n " << n << " slot " << s;
    }
  }
}

// The GPU's last pass with leaves of up to k primitives (lbvh_leaf_over_small_range, every
// internal node at once): from the root, each internal node reached covers more than k
// primitives, each leaf reached at most k, the leaves cover every sorted position once and in
// order, and each leaf is as large as allowed: its parent covers more than k.
TEST(LbvhSteps, LeavesOverSmallRangesFromEveryNodeAtOnce) {
  std::mt19937 rng(5);
  for (const uint32_t n : {2u, 3u, 7u, 64u, 1000u})
    for (const uint32_t k : {2u, 4u, 8u}) {
      std::vector<uint32_t> codes(n);
      for (uint32_t& c : codes) c = rng() % (2 * n) & 0x3fffffffu;
      std::sort(codes.begin(), codes.end());
      std::vector<uint32_t> prims(n);
      std::iota(prims.begin(), prims.end(), 0u);
      std::vector<Vec3f> lo(n, Vec3f(0)), hi(n, Vec3f(1));
      std::vector<BvhNode> nodes(2 * n - 1);
      std::vector<uint32_t> parents(2 * n - 1, ~0u);
      std::vector<LbvhRange> ranges(n - 1);
      for (uint32_t i = 0; i + 1 < n; ++i) {
        ranges[i] = lbvh_internal_node(codes.data(), n, i);
        lbvh_write_node(i, ranges[i], prims.data(), lo.data(), hi.data(), nodes.data(),
                        parents.data());
      }
      for (uint32_t i = n - 1; i-- > 0;)  // any order: each writes its own slot
        lbvh_leaf_over_small_range(i, ranges[i], k, nodes.data());
      uint32_t next = 0;  // the sorted position the next leaf (left to right) must start at
      struct Item {
        uint32_t slot, parent_size;
      };
      std::vector<Item> stack{{0, ~0u}};
      while (!stack.empty()) {
        const Item it = stack.back();
        stack.pop_back();
        const BvhNode& node = nodes[it.slot];
        if (node.count > 0) {
          EXPECT_EQ(node.first, next) << "n " << n << " k " << k;
          EXPECT_LE(node.count, k);
          EXPECT_GT(it.parent_size, k) << "a leaf whose parent was small enough";
          next = node.first + node.count;
          continue;
        }
        // An internal node's size: its children's ranges, found by walking down their edges.
        uint32_t a = node.first, b = node.first + 1;
        while (nodes[a].count == 0) a = nodes[a].first;
        while (nodes[b].count == 0) b = nodes[b].first + 1;
        const uint32_t size = nodes[b].first + nodes[b].count - nodes[a].first;
        EXPECT_GT(size, k) << "an internal node small enough to be a leaf";
        stack.push_back({node.first + 1, size});  // right pushed first: left pops first
        stack.push_back({node.first, size});
      }
      EXPECT_EQ(next, n) << "n " << n << " k " << k;
    }
}

// The GPU's threads reach the parents in any order; the boxes must not depend on it.
TEST(LbvhSteps, RefitIsTheSameInAnyLeafOrder) {
  const Scene scene = random_scene(300, 200, 4);
  const Bvh serial = build_lbvh(scene);
  ASSERT_EQ(serial.nodes.size(), 2 * serial.prims.size() - 1);
  // Rebuild the hierarchy without boxes, then refit from the leaves in a shuffled order.
  std::vector<BvhNode> nodes = serial.nodes;
  std::vector<uint32_t> parents(nodes.size(), 0), leaves;
  for (uint32_t s = 0; s < nodes.size(); ++s) {
    if (nodes[s].count > 0) {
      leaves.push_back(s);
    } else {
      parents[nodes[s].first] = parents[nodes[s].first + 1] = s;
      nodes[s].lo = nodes[s].hi = Vec3f(0);
    }
  }
  std::shuffle(leaves.begin(), leaves.end(), std::mt19937(5));
  std::vector<uint32_t> counters(nodes.size(), 0);
  for (const uint32_t s : leaves)
    lbvh_refit_upwards(s, nodes.data(), parents.data(), counters.data(), LbvhSerialSync{});
  ASSERT_EQ(std::memcmp(nodes.data(), serial.nodes.data(), nodes.size() * sizeof(BvhNode)), 0);
  for (uint32_t s = 0; s < nodes.size(); ++s) {
    if (nodes[s].count == 0) {
      EXPECT_EQ(counters[s], 2u) << "slot " << s;
    }
  }
}

TEST(LbvhBuild, InvariantsOnRandomAndFileScenes) {
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const Scene scene = random_scene(300 * seed, 200 * seed, seed);
    check_invariants(scene, build_lbvh(scene), 1);
  }
  const Scene bench = generate_paper_scene(1000, 1);
  check_invariants(bench, build_lbvh(bench), 1);
  for (const Scene& scene : file_scenes()) {
    SCOPED_TRACE(scene.name);
    check_invariants(scene, build_lbvh(scene), 1);
  }
}

// The leaves in sorted-code order: prims is a permutation sorted by (Morton code, id), and each
// leaf k holds prims[k] (before any collapse, which keeps the order).
TEST(LbvhBuild, PrimitivesInMortonOrder) {
  const Scene scene = random_scene(500, 300, 8);
  const Bvh bvh = build_lbvh(scene);
  std::vector<uint32_t> sorted = bvh.prims;
  std::sort(sorted.begin(), sorted.end());
  for (uint32_t i = 0; i < sorted.size(); ++i) ASSERT_EQ(sorted[i], i);
  EXPECT_EQ(bvh.leaf_count, bvh.prims.size());
  for (const BvhNode& n : bvh.nodes) {
    if (n.count > 0) {
      EXPECT_EQ(n.count, 1u);
    }
  }
}

TEST(LbvhBuild, OneTwoAndNoPrimitives) {
  Scene empty;
  const Bvh none = build_lbvh(empty);
  EXPECT_TRUE(none.nodes.empty());
  check_invariants(empty, none, 1);

  Scene one;
  one.add_material(Material{});
  one.add_sphere({1, 2, 3}, 0.5f, 0);
  const Bvh a = build_lbvh(one);
  ASSERT_EQ(a.nodes.size(), 1u);
  EXPECT_EQ(a.nodes[0].count, 1u);
  EXPECT_EQ(a.depth, 0u);
  check_invariants(one, a, 1);
  Counts<Fp32> c1;
  compare_lbvh<Fp32>(one, 500, 1, &c1);
  EXPECT_GT(c1.hits, 0u);

  Scene two = one;
  two.add_triangle(two.add_vertex({0, 0, 0}), two.add_vertex({1, 0, 0}), two.add_vertex({0, 1, 0}),
                   0);
  const Bvh b = build_lbvh(two);
  ASSERT_EQ(b.nodes.size(), 3u);
  EXPECT_EQ(b.nodes[0].count, 0u);
  EXPECT_EQ(b.nodes[0].first, 1u);
  EXPECT_EQ(b.depth, 1u);
  check_invariants(two, b, 1);
  Counts<Fp32> c2;
  compare_lbvh<Fp32>(two, 500, 2, &c2);
  EXPECT_GT(c2.hits, 0u);
}

// Identical centroids (identical spheres: a different radius could move the padded box's centre
// by an ulp): one Morton code for all, split by position alone.
TEST(LbvhBuild, IdenticalCentroids) {
  for (const uint32_t count : {2u, 3u, 17u, 5000u}) {
    Scene same;
    same.add_material(Material{});
    for (uint32_t i = 0; i < count; ++i) same.add_sphere({1, 2, 3}, 0.5f, 0);
    LbvhBuildInfo info;
    const Bvh bvh = build_lbvh(same, &info);
    SCOPED_TRACE(count);
    check_invariants(same, bvh, 1);
    EXPECT_EQ(info.collapsed, 0u);
    for (uint32_t k = 0; k < count; ++k) ASSERT_EQ(bvh.prims[k], k);  // ties in id order
    // A radix tree over the positions 0..count-1: depth ceil(log2(count)).
    uint32_t log2 = 0;
    while ((1u << log2) < count) ++log2;
    EXPECT_EQ(bvh.depth, log2);
    Counts<Fp32> c;
    compare_lbvh<Fp32>(same, 300, count, &c);
  }
}

// Codes that differ at every one of the 30 bits in turn (tiny spheres at 2^b along one axis after
// another) and then 64 at the same centre: the radix tree reaches depth 30 + 6 > kBvhMaxDepth, so
// the nodes at the limit become leaves over their ranges. Traversal stays exact.
TEST(LbvhBuild, DepthLimitCollapsesDeepSubtrees) {
  Scene chain;
  chain.add_material(Material{});
  chain.add_sphere({1023, 1023, 1023}, 0.01f, 0);  // the bounds: cells are unit cubes
  for (int bit = 0; bit < 30; ++bit) {
    const float v = float(1 << (bit / 3));
    const int axis = 2 - bit % 3;  // Morton bit 3k + 2 is x, 3k + 1 y, 3k z
    Vec3f c(0.5f);
    if (axis == 0) c.x += v;
    if (axis == 1) c.y += v;
    if (axis == 2) c.z += v;
    chain.add_sphere(c, 0.01f, 0);
  }
  for (int i = 0; i < 64; ++i) chain.add_sphere({0.5f, 0.5f, 0.5f}, 0.01f + 0.001f * float(i), 0);
  LbvhBuildInfo info;
  const Bvh bvh = build_lbvh(chain, &info);
  std::printf("[ lbvh     ] chain of %zu spheres: radix depth %u, %u nodes collapsed, depth %u\n",
              chain.spheres.size(), info.radix_depth, info.collapsed, bvh.depth);
  EXPECT_GT(info.radix_depth, kBvhMaxDepth);
  EXPECT_GT(info.collapsed, 0u);
  EXPECT_LE(bvh.depth, kBvhMaxDepth);
  check_invariants(chain, bvh, uint32_t(chain.spheres.size()));
  Counts<Fp32> c32;
  Counts<Fp64> c64;
  compare_accels<Fp32>(chain, bvh, 2000, 6, &c32);
  compare_accels<Fp64>(chain, bvh, 2000, 7, &c64);
  EXPECT_GT(c32.hits, 0u);
}

// Leaves of up to 2, 4 and 8 primitives: the same invariants (leaves within the size, every
// node reachable, compacted), fewer nodes, and BvhAccel still BruteForce's, exactly; on a
// random scene and the benchmark.
TEST(LbvhBuild, LeavesOverSmallRanges) {
  std::vector<Scene> scenes = {random_scene(500, 300, 4), generate_paper_scene(1000, 1)};
  for (const uint32_t k : {2u, 4u, 8u})
    for (const Scene& scene : scenes) {
      SCOPED_TRACE(std::to_string(k) + " per leaf, " + std::to_string(scene.spheres.size()));
      const Bvh one = build_lbvh(scene);
      const Bvh bvh = build_lbvh(scene, nullptr, k);
      check_invariants(scene, bvh, k);
      EXPECT_LT(bvh.nodes.size(), one.nodes.size());
      EXPECT_LT(bvh.depth, one.depth);
      EXPECT_EQ(bvh.prims, one.prims);
      Counts<Fp32> c;
      compare_accels<Fp32>(scene, bvh, 3000, k, &c);
      EXPECT_GT(c.hits, 0u);
    }
  const Bvh four = build_lbvh(scenes[1], nullptr, 4);
  std::printf("[ lbvh     ] benchmark, leaves of up to 4: %zu nodes (of %zu), depth %u\n",
              four.nodes.size(), 2 * scenes[1].spheres.size() - 1, four.depth);
  EXPECT_THROW(build_lbvh(scenes[0], nullptr, 0), std::invalid_argument);
}

TEST(LbvhAccel, ClosestAndOccludedEqualBruteForceOnRandomScenes) {
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const Scene scene = random_scene(200 * seed, 150 * seed, seed + 10);
    Counts<Fp32> c32;
    Counts<Fp64> c64;
    compare_lbvh<Fp32>(scene, 4000, seed, &c32);
    compare_lbvh<Fp64>(scene, 4000, seed, &c64);
    EXPECT_GT(c32.hits, c32.rays / 3);
    EXPECT_GT(c32.occluded, 0u);
  }
}

TEST(LbvhAccel, ClosestAndOccludedEqualBruteForceOnFileScenes) {
  for (const Scene& scene : file_scenes()) {
    SCOPED_TRACE(scene.name);
    Counts<Fp32> c32;
    Counts<Fp64> c64;
    compare_lbvh<Fp32>(scene, 2000, 3, &c32);
    compare_lbvh<Fp64>(scene, 2000, 4, &c64);
  }
}

// 100k spheres: valid, deterministic, exact; the build time beside the SAH build's.
// The SAH cost of the subtree at `root` (traversal steps and primitive tests, each weighted by
// the chance that a ray through the subtree's box meets the node's box): what a better or a
// worse tree costs a ray.
double sah_cost(const Bvh& bvh, uint32_t root) {
  const auto area = [&](uint32_t i) {
    const BvhNode& n = bvh.nodes[i];
    const double x = double(n.hi.x) - n.lo.x, y = double(n.hi.y) - n.lo.y,
                 z = double(n.hi.z) - n.lo.z;
    return x * y + y * z + z * x;
  };
  double cost = 0;
  std::vector<uint32_t> stack{root};
  while (!stack.empty()) {
    const uint32_t i = stack.back();
    stack.pop_back();
    const BvhNode& n = bvh.nodes[i];
    cost += area(i) / area(root) * (n.count > 0 ? n.count : 1);
    if (n.count == 0) stack.insert(stack.end(), {n.first, n.first + 1});
  }
  return cost;
}

// The child of the root whose subtree does not hold primitive `prim`.
uint32_t child_without(const Bvh& bvh, uint32_t prim) {
  const BvhNode& left = bvh.nodes[bvh.nodes[0].first];
  const bool left_is_it = left.count == 1 && bvh.prims[left.first] == prim;
  return bvh.nodes[0].first + (left_is_it ? 1 : 0);
}

// The paper's ground sphere (20,000 units across, centred 10,000 below the rest) must neither
// stretch the Morton grid nor sit deep in the tree (lbvh.h, lbvh_key): it is the root's left
// child, as in the SAH tree, and the tree over the other spheres costs about what the SAH
// tree's does. With the grid stretched over the ground, their heights fell into one or two of
// 1024 cells.
TEST(LbvhBuild, LargePrimitivesGoToTheRootAndDoNotStretchTheMortonGrid) {
  const Scene scene = generate_paper_scene(20000, 1);
  ASSERT_GT(scene.spheres[0].w, 1000.0f);  // the ground sphere
  const Bvh lbvh = build_lbvh(scene), sah = build_bvh(scene);
  const BvhNode& left = lbvh.nodes[lbvh.nodes[0].first];
  ASSERT_EQ(left.count, 1u);
  EXPECT_EQ(lbvh.prims[left.first], 0u);
  const double ours = sah_cost(lbvh, child_without(lbvh, 0));
  const double theirs = sah_cost(sah, child_without(sah, 0));
  std::printf(
      "[ lbvh     ] paper scene, 20000 spheres, below the ground's sibling: SAH cost "
      "LBVH %.1f, SAH tree %.1f (%.2fx)\n",
      ours, theirs, ours / theirs);
  EXPECT_LT(ours / theirs, 1.6);
}

TEST(LbvhBuild, HundredThousandSpheres) {
  Scene scene = generate_paper_scene(100000, 1);
  scene.name = "100k spheres";
  LbvhBuildInfo info;
  const Bvh bvh = build_lbvh(scene, &info);
  const Bvh sah = build_bvh(scene);
  std::printf(
      "[ lbvh     ] %zu spheres: LBVH %.1f ms (boxes and codes %.1f, sort %.1f, nodes %.1f, "
      "refit %.1f, depth check %.1f), depth %u, %zu nodes; SAH %.1f ms, depth %u, %zu nodes\n",
      scene.spheres.size(), bvh.build_ms, info.boxes_ms, info.sort_ms, info.nodes_ms, info.refit_ms,
      info.limit_ms, bvh.depth, bvh.nodes.size(), sah.build_ms, sah.depth, sah.nodes.size());
  RecordProperty("lbvh_build_ms_100k_spheres", std::to_string(bvh.build_ms));
  check_invariants(scene, bvh, info.collapsed ? uint32_t(scene.spheres.size()) : 1);
  EXPECT_EQ(bvh.nodes.size(), 2 * scene.spheres.size() - 1);
  const Bvh again = build_lbvh(scene);
  ASSERT_EQ(again.nodes.size(), bvh.nodes.size());
  EXPECT_EQ(again.prims, bvh.prims);
  EXPECT_EQ(std::memcmp(again.nodes.data(), bvh.nodes.data(), bvh.nodes.size() * sizeof(BvhNode)),
            0);
  Counts<Fp32> c32;
  Counts<Fp64> c64;
  compare_accels<Fp32>(scene, bvh, 500, 31, &c32);
  compare_accels<Fp64>(scene, bvh, 300, 32, &c64);
  EXPECT_GT(c32.hits, 0u);
}

}  // namespace
}  // namespace raylab
