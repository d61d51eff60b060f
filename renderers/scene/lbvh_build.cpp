#include "renderers/scene/lbvh_build.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>
#include <vector>

#include "renderers/core/lbvh.h"
#include "renderers/core/stopwatch.h"

namespace raylab {
namespace {

using Clock = std::chrono::steady_clock;

// 1024 cells over the extent, or 0 for a flat axis (lbvh_cell).
float cell_scale(float lo, float hi) {
  const float extent = hi - lo;
  const float scale = extent > 0 ? 1024.0f / extent : 0.0f;
  return std::isfinite(scale) ? scale : 0.0f;  // a denormal extent: treat as flat
}

// Deepest leaf below node 0, and the leaf count.
void measure(const std::vector<BvhNode>& nodes, uint32_t* depth, uint32_t* leaves) {
  *depth = 0;
  *leaves = 0;
  std::vector<std::pair<uint32_t, uint32_t>> stack{{0, 0}};  // (node, depth)
  while (!stack.empty()) {
    const auto [node, d] = stack.back();
    stack.pop_back();
    if (nodes[node].count > 0) {
      *depth = std::max(*depth, d);
      ++*leaves;
      continue;
    }
    stack.push_back({nodes[node].first, d + 1});
    stack.push_back({nodes[node].first + 1, d + 1});
  }
}

// The nodes reachable from the root, copied depth-first into a new array, each pair of
// siblings adjacent: what is left once internal nodes were made leaves.
void compact_reachable(std::vector<BvhNode>* nodes) {
  std::vector<BvhNode> out;
  out.reserve(nodes->size());
  out.push_back((*nodes)[0]);
  std::vector<std::pair<uint32_t, uint32_t>> copy{{0, 0}};  // (old slot, new slot)
  while (!copy.empty()) {
    const auto [from, to] = copy.back();
    copy.pop_back();
    if (out[to].count > 0) continue;
    const uint32_t child = (*nodes)[from].first, at = uint32_t(out.size());
    out.push_back((*nodes)[child]);
    out.push_back((*nodes)[child + 1]);
    out[to].first = at;
    copy.push_back({child, at});
    copy.push_back({child + 1, at + 1});
  }
  out.shrink_to_fit();
  *nodes = std::move(out);
}

// Each internal node whose subtree holds at most max_leaf primitives becomes a leaf over them,
// the highest first: the tree lbvh_leaf_over_small_range makes on the GPU (run on every internal
// node, it makes the same nodes leaves; those below them are unreachable either way). Here the
// ranges come from the tree itself, so a tree the depth limit cut takes it too.
void leaves_over_small_ranges(uint32_t max_leaf, std::vector<BvhNode>* nodes) {
  std::vector<BvhNode>& tree = *nodes;
  // Each node's sorted range [first, end), children before parents: an explicit post-order.
  std::vector<uint32_t> first(tree.size()), end(tree.size());
  std::vector<std::pair<uint32_t, bool>> stack{{0, false}};  // (node, children done)
  while (!stack.empty()) {
    const auto [node, done] = stack.back();
    stack.pop_back();
    const BvhNode& n = tree[node];
    if (n.count > 0) {
      first[node] = n.first;
      end[node] = n.first + n.count;
    } else if (done) {
      first[node] = first[n.first];
      end[node] = end[n.first + 1];
    } else {
      stack.push_back({node, true});
      stack.push_back({n.first, false});
      stack.push_back({n.first + 1, false});
    }
  }
  std::vector<uint32_t> visit{0};
  while (!visit.empty()) {
    const uint32_t node = visit.back();
    visit.pop_back();
    BvhNode& n = tree[node];
    if (n.count > 0) continue;
    if (end[node] - first[node] <= max_leaf) {
      n.first = first[node];
      n.count = end[node] - first[node];
      continue;
    }
    visit.push_back(n.first);
    visit.push_back(n.first + 1);
  }
}

// Every internal node at depth kBvhMaxDepth becomes a leaf over its whole sorted range (the
// prims of a subtree are contiguous); the caller compacts. Returns the number of nodes
// collapsed. `nodes` is in Karras's slots (lbvh_slot), which this reads.
uint32_t limit_depth(const std::vector<uint32_t>& codes, std::vector<BvhNode>* nodes) {
  const uint32_t n = uint32_t(codes.size());
  uint32_t collapsed = 0;
  std::vector<std::pair<uint32_t, uint32_t>> stack{{0, 0}};
  while (!stack.empty()) {
    const auto [slot, d] = stack.back();
    stack.pop_back();
    BvhNode& node = (*nodes)[slot];
    if (node.count > 0) continue;
    if (d == kBvhMaxDepth) {
      // An internal node's slot is 2i or 2i + 1 for Karras's node i (lbvh_slot).
      const LbvhRange r = lbvh_internal_node(codes.data(), n, slot / 2);
      node.first = r.first;
      node.count = r.last - r.first + 1;
      ++collapsed;
      continue;
    }
    stack.push_back({node.first, d + 1});
    stack.push_back({node.first + 1, d + 1});
  }
  return collapsed;
}

}  // namespace

Bvh build_lbvh(const Scene& scene, LbvhBuildInfo* info, uint32_t max_leaf) {
  if (max_leaf == 0) throw std::invalid_argument("build_lbvh: leaves of at least 1 primitive");
  const auto start = Clock::now();
  LbvhBuildInfo local;
  LbvhBuildInfo& stats = info ? *info : local;
  stats = LbvhBuildInfo();
  Bvh bvh;
  const uint32_t n = uint32_t(scene.spheres.size() + scene.triangles.size());
  if (n == 0) {
    bvh.build_ms = ms_since(start);
    return bvh;
  }

  // 1. Boxes, centres (as the SAH build takes them), their bounds, Morton codes.
  auto t = Clock::now();
  std::vector<Vec3f> box_lo(n), box_hi(n), centre(n);
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(n); ++i) {
    const size_t k = size_t(i);
    primitive_box(scene, uint32_t(i), &box_lo[k], &box_hi[k]);
    centre[k] = {0.5f * box_lo[k].x + 0.5f * box_hi[k].x, 0.5f * box_lo[k].y + 0.5f * box_hi[k].y,
                 0.5f * box_lo[k].z + 0.5f * box_hi[k].z};
  }
  const auto grow = [](Vec3f& lo, Vec3f& hi, const Vec3f& c) {
    lo = {std::min(lo.x, c.x), std::min(lo.y, c.y), std::min(lo.z, c.z)};
    hi = {std::max(hi.x, c.x), std::max(hi.y, c.y), std::max(hi.z, c.z)};
  };
  Vec3f lo = centre[0], hi = centre[0];
  for (const Vec3f& c : centre) grow(lo, hi, c);
  // The grid over the centres of all but the large primitives (lbvh.h), if any are left.
  const float threshold = lbvh_large_threshold(lo, hi);
  std::vector<uint8_t> large(n);
  {
    Vec3f grid_lo(INFINITY, INFINITY, INFINITY), grid_hi(-INFINITY, -INFINITY, -INFINITY);
    for (uint32_t k = 0; k < n; ++k) {
      large[k] = lbvh_extent(box_lo[k], box_hi[k]) > threshold;
      if (!large[k]) grow(grid_lo, grid_hi, centre[k]);
    }
    if (grid_lo.x <= grid_hi.x) {
      lo = grid_lo;
      hi = grid_hi;
    }
  }
  const Vec3f scale(cell_scale(lo.x, hi.x), cell_scale(lo.y, hi.y), cell_scale(lo.z, hi.z));
  // The sort key: code above, primitive id below, so equal codes keep id order.
  std::vector<uint64_t> keys(n);
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(n); ++i)
    keys[size_t(i)] =
        (uint64_t(lbvh_key(lbvh_morton30(centre[size_t(i)], lo, scale), large[size_t(i)] != 0))
         << 32) |
        uint64_t(i);
  stats.boxes_ms = ms_since(t);

  // 2. Sort.
  t = Clock::now();
  std::sort(keys.begin(), keys.end());
  std::vector<uint32_t> codes(n);
  bvh.prims.resize(n);
  for (uint32_t k = 0; k < n; ++k) {
    codes[k] = uint32_t(keys[k] >> 32);
    bvh.prims[k] = uint32_t(keys[k]);
  }
  std::vector<uint64_t>().swap(keys);
  stats.sort_ms = ms_since(t);

  if (n == 1) {
    BvhNode leaf;
    leaf.lo = box_lo[0];
    leaf.hi = box_hi[0];
    leaf.first = 0;
    leaf.count = 1;
    bvh.nodes.push_back(leaf);
    bvh.depth = 0;
    bvh.leaf_count = 1;
    bvh.build_ms = ms_since(start);
    return bvh;
  }

  // 3. Internal nodes, each on its own (one GPU thread each), and the leaves they point to.
  t = Clock::now();
  bvh.nodes.resize(2 * size_t(n) - 1);
  std::vector<uint32_t> parents(bvh.nodes.size(), 0);
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < int64_t(n) - 1; ++i) {
    const LbvhRange r = lbvh_internal_node(codes.data(), n, uint32_t(i));
    lbvh_write_node(uint32_t(i), r, bvh.prims.data(), box_lo.data(), box_hi.data(),
                    bvh.nodes.data(), parents.data());
  }
  stats.nodes_ms = ms_since(t);

  // 4. Boxes bottom-up: the GPU's atomic-counter walk, one leaf after the other.
  t = Clock::now();
  std::vector<uint32_t> counters(bvh.nodes.size(), 0);
  for (uint32_t slot = 0; slot < bvh.nodes.size(); ++slot)
    if (bvh.nodes[slot].count > 0)
      lbvh_refit_upwards(slot, bvh.nodes.data(), parents.data(), counters.data(), LbvhSerialSync{});
  stats.refit_ms = ms_since(t);

  // 5. The traversal's stack bound, on the radix tree (Karras's slots, which limit_depth reads).
  t = Clock::now();
  measure(bvh.nodes, &bvh.depth, &bvh.leaf_count);
  stats.radix_depth = bvh.depth;
  if (bvh.depth > kBvhMaxDepth) stats.collapsed = limit_depth(codes, &bvh.nodes);
  // 6. Leaves over small ranges, the GPU's last pass (lbvh.h). Then, where either step made
  // internal nodes leaves, only the reachable nodes, once.
  if (max_leaf > 1) leaves_over_small_ranges(max_leaf, &bvh.nodes);
  if (stats.collapsed > 0 || max_leaf > 1) {
    compact_reachable(&bvh.nodes);
    measure(bvh.nodes, &bvh.depth, &bvh.leaf_count);
  }
  stats.limit_ms = ms_since(t);
  bvh.build_ms = ms_since(start);
  return bvh;
}

}  // namespace raylab
