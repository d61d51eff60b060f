// Host-side build of the BVH that BvhAccel (renderers/core/bvh.h) traverses: binned SAH over
// sphere boxes (centre +- radius) and triangle boxes.
#pragma once

#include <cstdint>
#include <vector>

#include "renderers/core/bvh.h"
#include "renderers/scene/scene.h"

namespace raylab {

struct Bvh {
  std::vector<BvhNode> nodes;   // node 0 is the root; empty for a scene without primitives
  std::vector<uint32_t> prims;  // leaf ranges index this; primitive ids as in intersect.h
  double build_ms = 0;          // wall time of build_bvh
  uint32_t depth = 0;           // deepest leaf (root = 0), at most kBvhMaxDepth
  uint32_t leaf_count = 0;

  BvhView view() const { return {nodes.data(), prims.data(), uint32_t(nodes.size())}; }
};

// Binned SAH (16 bins per axis over the centroid bounds, all three axes), leaves of at most 4
// primitives; a median split where SAH cannot split (coincident centroids) or where the depth
// limit kBvhMaxDepth would otherwise be reached. Each primitive's box is padded outwards by a
// relative epsilon of its coordinates' magnitude and size, so float rounding in the box or in the
// primitive tests cannot put a hit outside its box (see bvh.h).
Bvh build_bvh(const Scene& scene);

// The padded box of primitive `prim` (spheres 0..S-1, triangles S..S+T-1), as the build uses it.
void primitive_box(const Scene& scene, uint32_t prim, Vec3f* lo, Vec3f* hi);

}  // namespace raylab
