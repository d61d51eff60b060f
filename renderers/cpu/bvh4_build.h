// The wide BVHs of renderers/cpu/bvh4.h, collapsed from the binned-SAH binary tree
// (renderers/scene/bvh_build.h): each W-wide node takes a binary node's two children and then,
// while it has fewer than W, opens the interior child of largest surface area into its two.
// Leaves stay the binary tree's (at most 4 primitives each), in the same primitive list.
#pragma once

#include <cstdint>
#include <vector>

#include "renderers/core/bvh_wide_node.h"
#include "renderers/scene/bvh_build.h"

namespace raylab {

struct Bvh4 {
  std::vector<Bvh4Node> nodes;   // node 0 is the root; empty for a scene without primitives
  std::vector<Bvh8Node> nodes8;  // the 8-wide tree, where collapse_bvh4 was asked for it
  std::vector<uint32_t> prims;   // leaf references index this; primitive ids as in intersect.h
  double build_ms = 0;           // the binary build and the collapse
  double collapse_ms = 0;        // the collapse alone
  uint32_t depth = 0;            // deepest leaf reference, the root's children at depth 1
  uint32_t leaf_count = 0;
  uint32_t depth8 = 0;        // the 8-wide tree's
  uint32_t binary_nodes = 0;  // the tree it was collapsed from

  // The 8-wide tree when there is one (traversed with AVX2: only where cpu_has_avx2()).
  Bvh4View view() const {
    return {nodes.data(), prims.data(), uint32_t(nodes.size()),
            nodes8.empty() ? nullptr : nodes8.data(), uint32_t(nodes8.size())};
  }
};

// Whether this CPU runs the 8-wide traversal (AVX2).
bool cpu_has_avx2();

// Collapses `binary` (any tree of bvh.h's layout at most kBvhMaxDepth deep, leaves of at most
// kBvh4MaxLeafCount primitives, fewer than 2^28 primitives; throws std::invalid_argument
// otherwise). The children of a node are in the binary tree's left-to-right order. With
// `eight`, the 8-wide tree too.
Bvh4 collapse_bvh4(const Bvh& binary, bool eight = false);

// build_bvh(scene), then collapse_bvh4.
Bvh4 build_bvh4(const Scene& scene, bool eight = false);

}  // namespace raylab
