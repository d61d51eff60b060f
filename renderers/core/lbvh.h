// The LBVH build (Karras, "Maximizing Parallelism in the Construction of BVHs, Octrees, and k-d
// Trees", HPG 2012) as host/device steps, each one thread's work on the GPU and one loop
// iteration on the CPU (renderers/scene/lbvh_build.cpp is the CPU driver):
//
//   1. lbvh_morton30: a 30-bit Morton code per primitive, of its box centre normalised to the
//      bounds of all centres (one thread per primitive);
//   2. sort the (code, primitive id) pairs (a radix sort on the GPU, std::sort on the CPU);
//   3. lbvh_internal_node + lbvh_write_node: internal node i's key range and split, from the
//      sorted codes alone, written straight into BvhNode layout (one thread per internal node);
//   4. lbvh_refit_upwards: the boxes, bottom-up from each leaf, the second child to arrive
//      merging (one thread per node slot, an atomic counter per node on the GPU).
//
// The result is the tree BvhAccel (bvh.h) traverses, in its layout: 32-byte nodes, node 0 the
// root, siblings adjacent (count == 0: children at first and first + 1; count > 0: a leaf over
// prims[first .. first + count)). Karras numbers internal nodes 0..n-2 and leaves 0..n-1 in two
// arrays, with the children of internal node i at split index g: left = (leaf or internal) g,
// right = (leaf or internal) g + 1. Each g in 0..n-2 is the split of exactly one internal node
// (the lowest common ancestor of leaves g and g+1), so the pair of children of the node that
// splits at g can go to slots 2g+1 and 2g+2: no prefix sum, no second pass. The slot of internal
// node i follows from its range [first, last], of which Karras's i is one end: i == last means it
// is the left child of the node that splits at i (slot 2i+1), i == first the right child of the
// node that splits at i-1 (slot 2i; the root, i = 0 = first, gets slot 0). 2n-1 nodes in all.
// prims[k] is the primitive id of sorted position k, and leaf k covers prims[k .. k+1).
//
// Duplicate codes: the key is the code with the sorted position appended (Karras section 4), so
// identical centroids still give distinct keys and a tree of depth about log2 of their count.
//
// Leaves hold one primitive, or with max_leaf > 1 (lbvh_leaf_over_small_range, after the boxes)
// up to max_leaf: each internal node whose range is that small becomes a leaf over it, as the
// SAH build's leaves hold up to 4, for fewer steps and a smaller part of the tree in the cache.
// Its descendants stay in the array, unreachable. A radix tree over 31 + 32 key bits can be deeper
// than the traversal stack (kBvhMaxDepth); the CPU driver then makes each internal node at that
// depth a leaf over its whole range (its descendants become unreachable) and compacts the node
// array.
#pragma once

#include <cstdint>

#include "bvh.h"

namespace raylab {

// 10 bits (0..1023) spread to every third bit of 30: b9..b0 -> b9 0 0 b8 0 0 ... b0.
RAYLAB_HD RAYLAB_INLINE uint32_t lbvh_spread_bits(uint32_t v) {
  v &= 0x3ffu;
  v = (v | (v << 16)) & 0x030000ffu;
  v = (v | (v << 8)) & 0x0300f00fu;
  v = (v | (v << 4)) & 0x030c30c3u;
  v = (v | (v << 2)) & 0x09249249u;
  return v;
}

// One axis of a centre in the 1024-cell grid over [lo, lo + 1024 / scale): scale is 1024 divided
// by the bounds' extent on that axis, or 0 for a flat axis (every centre in cell 0).
RAYLAB_HD RAYLAB_INLINE uint32_t lbvh_cell(float c, float lo, float scale) {
  const float x = (c - lo) * scale;
  // Written so that NaN goes to cell 0; 1023.0f and below convert exactly.
  if (!(x > 0.0f)) return 0;
  if (x >= 1023.0f) return 1023;
  return uint32_t(x);
}

// Large primitives. One far larger than the spread of all centres (the paper's ground sphere:
// 20,000 units across, its centre 10,000 below the others) would stretch the Morton grid over
// nothing: on the paper's scene the y axis would run from -10,004 to 7, and 1,000,000 spheres
// within 10 units of height would share one or two of its 1024 cells. And wherever its code put
// it, every ancestor of its leaf would have its box, which every ray enters. So the grid spans
// the centres of the other primitives, and the key has one bit above the 30 of the Morton code,
// set for the primitives that are not large (lbvh_key): the root splits at that bit, the large
// ones on its left, as the SAH build isolates the ground sphere at the root. Large: a box
// extent above kLbvhLargeFraction of the all-centre bounds' extent.
constexpr float kLbvhLargeFraction = 0.25f;

RAYLAB_HD RAYLAB_INLINE float lbvh_extent(const Vec3f& lo, const Vec3f& hi) {
  const float x = hi.x - lo.x, y = hi.y - lo.y, z = hi.z - lo.z;
  const float xy = x > y ? x : y;
  return xy > z ? xy : z;
}

// The largest extent a primitive's box may have and still span the grid; `lo`, `hi`: the
// bounds of every centre. (A power-of-two factor: exact, the same on host and device.)
RAYLAB_HD RAYLAB_INLINE float lbvh_large_threshold(const Vec3f& lo, const Vec3f& hi) {
  return kLbvhLargeFraction * lbvh_extent(lo, hi);
}

constexpr uint32_t kLbvhSmallBit = 1u << 30;
constexpr int kLbvhKeyBits = 31;  // what the radix sort sorts

// The 31-bit key of a primitive: its Morton code, with kLbvhSmallBit for the not-large ones.
RAYLAB_HD RAYLAB_INLINE uint32_t lbvh_key(uint32_t morton30, bool large) {
  return large ? morton30 : morton30 | kLbvhSmallBit;
}

// The Morton code of a box centre: x in the highest of each three bits, then y, then z.
// `lo` is the lowest corner of the centres' bounds, `scale` per axis as lbvh_cell takes it.
RAYLAB_HD RAYLAB_INLINE uint32_t lbvh_morton30(const Vec3f& centre, const Vec3f& lo,
                                               const Vec3f& scale) {
  return (lbvh_spread_bits(lbvh_cell(centre.x, lo.x, scale.x)) << 2) |
         (lbvh_spread_bits(lbvh_cell(centre.y, lo.y, scale.y)) << 1) |
         lbvh_spread_bits(lbvh_cell(centre.z, lo.z, scale.z));
}

// Leading zeros of a non-zero 32-bit word.
RAYLAB_HD RAYLAB_INLINE int lbvh_clz(uint32_t x) {
#if defined(__CUDA_ARCH__)
  return __clz(int(x));
#else
  return __builtin_clz(x);
#endif
}

// Karras's delta(i, j): the length of the common prefix of the keys at sorted positions i and j,
// -1 when j is outside [0, n). Equal codes compare their positions instead, past all 32 code bits
// (a 31-bit key in a 32-bit word: distinct keys give 1..31, equal keys 32..63).
RAYLAB_HD RAYLAB_INLINE int lbvh_delta(const uint32_t* codes, uint32_t n, int64_t i, int64_t j) {
  if (j < 0 || j >= int64_t(n)) return -1;
  const uint32_t a = codes[i], b = codes[j];
  if (a != b) return lbvh_clz(a ^ b);
  return 32 + lbvh_clz(uint32_t(i) ^ uint32_t(j));
}

// Internal node i (0 <= i < n - 1, n >= 2): the sorted positions it covers and where it splits.
// Its left child covers [first, split], its right child [split + 1, last].
struct LbvhRange {
  uint32_t first, last, split;
};

// Karras's Figure 4, from the sorted codes alone.
RAYLAB_HD RAYLAB_INLINE LbvhRange lbvh_internal_node(const uint32_t* codes, uint32_t n,
                                                     uint32_t node) {
  const int64_t i = node;
  // Direction of the range: towards the neighbour that shares the longer prefix (never equal:
  // the keys are distinct).
  const int64_t d = lbvh_delta(codes, n, i, i + 1) - lbvh_delta(codes, n, i, i - 1) > 0 ? 1 : -1;
  // Upper bound on the range's length, then its other end j by binary search.
  const int delta_min = lbvh_delta(codes, n, i, i - d);
  int64_t l_max = 2;
  while (lbvh_delta(codes, n, i, i + l_max * d) > delta_min) l_max *= 2;
  int64_t l = 0;
  for (int64_t t = l_max / 2; t >= 1; t /= 2)
    if (lbvh_delta(codes, n, i, i + (l + t) * d) > delta_min) l += t;
  const int64_t j = i + l * d;
  // The split: the last position (from i) whose key shares more than the node's prefix with i.
  const int delta_node = lbvh_delta(codes, n, i, j);
  int64_t s = 0;
  int64_t t = l;
  do {
    t = (t + 1) / 2;  // ceil(l / 2), ceil(l / 4), ..., 1
    if (lbvh_delta(codes, n, i, i + (s + t) * d) > delta_node) s += t;
  } while (t > 1);
  const int64_t split = i + s * d + (d < 0 ? -1 : 0);
  LbvhRange r;
  r.first = uint32_t(d > 0 ? i : j);
  r.last = uint32_t(d > 0 ? j : i);
  r.split = uint32_t(split);
  return r;
}

// The node slot (index into the BvhNode array) of internal node `node` with range r.
RAYLAB_HD RAYLAB_INLINE uint32_t lbvh_slot(uint32_t node, const LbvhRange& r) {
  return r.last == node ? 2 * node + 1 : 2 * node;
}

// Writes internal node `node` (range r) at its slot, and its children that are leaves at theirs
// (a child that is an internal node writes itself), and every child's parent slot. Leaf boxes
// come from the primitives' boxes (box_lo/box_hi, by primitive id, padded as bvh_build.h pads
// them); the internal node's box is left for lbvh_refit_upwards. `parents` has 2n-1 entries;
// the root's is never written.
RAYLAB_HD RAYLAB_INLINE void lbvh_write_node(uint32_t node, const LbvhRange& r,
                                             const uint32_t* sorted_prims, const Vec3f* box_lo,
                                             const Vec3f* box_hi, BvhNode* nodes,
                                             uint32_t* parents) {
  const uint32_t slot = lbvh_slot(node, r);
  const uint32_t left = 2 * r.split + 1, right = left + 1;
  nodes[slot].first = left;
  nodes[slot].count = 0;
  parents[left] = slot;
  parents[right] = slot;
  if (r.first == r.split) {
    const uint32_t prim = sorted_prims[r.split];
    nodes[left].lo = box_lo[prim];
    nodes[left].hi = box_hi[prim];
    nodes[left].first = r.split;
    nodes[left].count = 1;
  }
  if (r.last == r.split + 1) {
    const uint32_t prim = sorted_prims[r.split + 1];
    nodes[right].lo = box_lo[prim];
    nodes[right].hi = box_hi[prim];
    nodes[right].first = r.split + 1;
    nodes[right].count = 1;
  }
}

// After lbvh_refit_upwards: internal node `node` (range r) becomes a leaf over its whole sorted
// range when that holds at most max_leaf primitives (the primitives of a subtree are contiguous
// in sorted order). Its box, the union of its range's boxes, stays. Every internal node may run
// it at once: each writes its own slot only, and a descendant made a leaf is never reached.
RAYLAB_HD RAYLAB_INLINE void lbvh_leaf_over_small_range(uint32_t node, const LbvhRange& r,
                                                        uint32_t max_leaf, BvhNode* nodes) {
  const uint32_t size = r.last - r.first + 1;
  if (size > max_leaf) return;
  BvhNode& leaf = nodes[lbvh_slot(node, r)];
  leaf.first = r.first;
  leaf.count = size;
}

// Serial memory operations for lbvh_refit_upwards. A GPU caller passes its own with the same two
// members: arrive() as __threadfence() then atomicAdd(counter, 1) (the fence publishes this
// thread's box before the sibling's thread can see the count), and load() reading through L2
// (__ldcg, or volatile), since the sibling's box was written by another SM.
struct LbvhSerialSync {
  RAYLAB_HD uint32_t arrive(uint32_t* counter) const { return (*counter)++; }
  RAYLAB_HD BvhNode load(const BvhNode* node) const { return *node; }
};

// From the node at `slot` (a leaf, its box written) to the root: at each parent the first of the
// two children to arrive stops, the second merges both boxes into the parent and goes on. Run
// once per leaf with every counter zero first (2n-1 counters, by slot); all leaves done, every
// internal box is the union of its children's. Boxes are floats merged by min/max: exact, so the
// order of arrival cannot change them.
template <typename Sync>
RAYLAB_HD void lbvh_refit_upwards(uint32_t slot, BvhNode* nodes, const uint32_t* parents,
                                  uint32_t* counters, const Sync& sync) {
  while (slot != 0) {
    const uint32_t parent = parents[slot];
    if (sync.arrive(&counters[parent]) == 0) return;  // the sibling is not done yet
    const uint32_t first = nodes[parent].first;
    const BvhNode a = sync.load(&nodes[first]), b = sync.load(&nodes[first + 1]);
    nodes[parent].lo = {a.lo.x < b.lo.x ? a.lo.x : b.lo.x, a.lo.y < b.lo.y ? a.lo.y : b.lo.y,
                        a.lo.z < b.lo.z ? a.lo.z : b.lo.z};
    nodes[parent].hi = {a.hi.x > b.hi.x ? a.hi.x : b.hi.x, a.hi.y > b.hi.y ? a.hi.y : b.hi.y,
                        a.hi.z > b.hi.z ? a.hi.z : b.hi.z};
    slot = parent;
  }
}

}  // namespace raylab
