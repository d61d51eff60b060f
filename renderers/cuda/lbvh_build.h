// The BVH built on the GPU: the linear BVH of renderers/core/lbvh.h, the tree the host driver
// (renderers/scene/lbvh_build.h) builds, in the node layout BvhAccel traverses (bvh.h). For
// large scenes, where the host's SAH build takes seconds.
#pragma once

#include <cstdint>

#include "renderers/core/bvh.h"
#include "renderers/core/scene_view.h"
#include "renderers/cuda/device_buffer.h"

namespace raylab {

struct DeviceBvh {
  DeviceBuffer<BvhNode> nodes;  // 2n - 1 for n primitives, fewer reachable with larger leaves
  DeviceBuffer<uint32_t> prims;
  uint32_t node_count = 0;
  // The build on the GPU by CUDA events: boxes, Morton codes, sort, hierarchy, bounds. The
  // buffers are allocated before the first event and not counted.
  double build_ms = 0;
  BvhView view() const { return {nodes.get(), prims.get(), node_count}; }
};

// The most primitives a leaf may hold (lbvh.h, lbvh_leaf_over_small_range): 1 is Karras's tree.
constexpr uint32_t kLbvhMaxLeafSize = 8;

// `scene` points at device arrays (DeviceScene::view()). Synchronous: returns when built.
// max_leaf: 1 to kLbvhMaxLeafSize primitives a leaf.
void build_lbvh_on_gpu(const SceneView& scene, DeviceBvh* out, uint32_t max_leaf = 1);

}  // namespace raylab
