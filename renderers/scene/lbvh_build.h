// Host driver of the LBVH build (renderers/core/lbvh.h): the same steps a CUDA build runs as
// kernels, here as loops (OpenMP where each iteration is independent, as the GPU's threads
// are), with std::sort for the sort. Produces a Bvh in the layout of the binned-SAH build
// (bvh_build.h), so BvhAccel traverses it unchanged and returns the same hits.
#pragma once

#include <cstdint>

#include "renderers/scene/bvh_build.h"
#include "renderers/scene/scene.h"

namespace raylab {

struct LbvhBuildInfo {
  uint32_t radix_depth = 0;  // deepest leaf of the radix tree, before the depth limit
  uint32_t collapsed = 0;    // internal nodes at kBvhMaxDepth made leaves over their range
  double boxes_ms = 0;       // primitive boxes, centre bounds and Morton codes
  double sort_ms = 0;        // std::sort of the (code, primitive id) keys
  double nodes_ms = 0;       // lbvh_internal_node + lbvh_write_node for every internal node
  double refit_ms = 0;       // lbvh_refit_upwards from every leaf
  double limit_ms = 0;       // depth check, and the collapse and compaction when needed
};

// Karras's LBVH over the scene's primitives: 30-bit Morton codes of the padded boxes' centres
// (primitive_box, as the SAH build pads them) in the bounds of the centres of all but the large
// primitives, which go below the root's left child (lbvh.h, lbvh_key); leaves of one
// primitive, 2n - 1 nodes laid out as lbvh.h describes. Where the radix tree is deeper than
// kBvhMaxDepth, every internal node at that depth becomes a leaf over its range and the nodes
// are compacted (depth-first, siblings adjacent): then leaves may hold more than one primitive.
// With max_leaf > 1, each internal node whose subtree holds at most max_leaf primitives is then
// made a leaf over them, as the GPU build does it (lbvh_leaf_over_small_range), and the nodes
// compacted. Deterministic: the same scene gives the same tree, whatever the thread count.
Bvh build_lbvh(const Scene& scene, LbvhBuildInfo* info = nullptr, uint32_t max_leaf = 1);

}  // namespace raylab
