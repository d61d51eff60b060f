// The node of the wide BVHs (W = 4 or 8 children), shared by the CPU's SIMD traversal
// (renderers/cpu/bvh4.h) and the GPU's one-lane-per-ray traversal (bvh4_lane.h), with the child
// references and the stack bound both rely on. Built by collapsing the binned-SAH binary tree
// (renderers/cpu/bvh4_build.h).
#pragma once

#include <cstdint>

#include "bvh.h"

namespace raylab {

// A child reference: an interior child is its node's index; a leaf child has the top bit set,
// its first index into the primitive list in bits 3..30 and its primitive count (1..7) in bits
// 0..2. The binary build's leaves hold at most 4 primitives.
constexpr uint32_t kBvh4LeafBit = 0x80000000u;
constexpr uint32_t kBvh4MaxLeafFirst = (1u << 28) - 1;
constexpr uint32_t kBvh4MaxLeafCount = 7;

constexpr uint32_t bvh4_leaf_ref(uint32_t first, uint32_t count) {
  return kBvh4LeafBit | (first << 3) | count;
}
constexpr bool bvh4_is_leaf(uint32_t ref) {
  return (ref & kBvh4LeafBit) != 0;
}
constexpr uint32_t bvh4_leaf_first(uint32_t ref) {
  return (ref & ~kBvh4LeafBit) >> 3;
}
constexpr uint32_t bvh4_leaf_count(uint32_t ref) {
  return ref & 7u;
}

// One node of W children (W = 4 or 8): the children's boxes as six planes of W floats
// (bounds[2a][k] is child k's low bound on axis a, bounds[2a + 1][k] its high bound), so each
// plane is one aligned SIMD load (16 B for W = 4, 32 B for W = 8) and the W slab tests of an
// axis are one subtraction and one multiplication; then the W child references and the mask of
// the slots in use (a node has 1 to W children).
//   W = 4: 96 + 16 + 4 B, padded to 128 and aligned to 64: exactly two cache lines, never a
//   third. (A binary node is 32 B for two boxes; this is 32 B a box, for a quarter of the steps
//   and one test of four boxes instead of four of one.)
//   W = 8: 192 + 32 + 4 B, padded to 256: four cache lines.
// An unused slot's box is left empty (lo = +inf, hi = -inf) but is never relied on: the mask
// drops it.
template <uint32_t W>
struct alignas(64) BvhWideNode {
  static constexpr uint32_t kWidth = W;
  float bounds[6][W];
  uint32_t child[W];
  uint32_t mask = 0;  // bit k: slot k holds a child
  uint32_t pad[W == 4 ? 3 : 7] = {};
};
using Bvh4Node = BvhWideNode<4>;
using Bvh8Node = BvhWideNode<8>;
static_assert(sizeof(Bvh4Node) == 128, "Bvh4Node is two 64 B cache lines");
static_assert(sizeof(Bvh8Node) == 256, "Bvh8Node is four 64 B cache lines");

// The binary tree is at most kBvhMaxDepth deep and every wide level spans at least one binary
// level, so a leaf reference sits at most kBvhMaxDepth levels below the root and an interior
// node at most kBvhMaxDepth - 1. A visit defers at most W - 1 of its W children, so while a
// node of depth d is visited at most (W - 1) (d + 1) <= (W - 1) kBvhMaxDepth references wait:
// a stack of kBvhWideStackSize<W> never overflows (the collapse refuses a deeper tree).
template <uint32_t W>
constexpr uint32_t kBvhWideStackSize = (W - 1) * kBvhMaxDepth;

// A non-owning view of a built wide tree: node 0 is the root; prims holds primitive ids as in
// intersect.h. Attached to a SceneView through host_accel (bvh4_build.h). With nodes8 set, the
// 8-wide tree (over the same prims) is traversed instead of the 4-wide one: set it only where
// the CPU has AVX2.
struct Bvh4View {
  const Bvh4Node* nodes = nullptr;
  const uint32_t* prims = nullptr;
  uint32_t node_count = 0;
  const Bvh8Node* nodes8 = nullptr;
  uint32_t node8_count = 0;
};

}  // namespace raylab
