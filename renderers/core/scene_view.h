// A non-owning view of a scene's arrays: what a renderer reads. The host Scene (renderers/scene)
// hands one out for its own vectors; a CUDA variant builds one over device copies.
#pragma once

#include "scene_types.h"

namespace raylab {

struct BvhNode;  // bvh.h
template <uint32_t W>
struct BvhWideNode;  // bvh_wide_node.h

struct SceneView {
  const Vec4f* spheres = nullptr;  // centre xyz, radius w
  const uint32_t* sphere_material = nullptr;
  uint32_t sphere_count = 0;

  const Vec3f* vertices = nullptr;
  const Vec3u* triangles = nullptr;  // vertex indices
  const uint32_t* triangle_material = nullptr;
  uint32_t vertex_count = 0;
  uint32_t triangle_count = 0;

  const Material* materials = nullptr;
  uint32_t material_count = 0;

  const Light* lights = nullptr;
  uint32_t light_count = 0;

  Vec3f ambient{1, 1, 1};  // ambient light colour times intensity
  Vec3f background{0, 0, 0};
  Camera camera;
  uint32_t features = 0;

  // The acceleration structure, for Accel policies that have one (BvhAccel, bvh.h); BruteForce
  // ignores it, and BvhAccel falls back to brute force while bvh_node_count is 0.
  const BvhNode* bvh_nodes = nullptr;
  const uint32_t* bvh_prims = nullptr;  // primitive ids of the leaves, as in intersect.h
  uint32_t bvh_node_count = 0;
  // The same tree collapsed to four children a node (bvh_wide_node.h), over the same primitive
  // list, for Bvh4LaneAccelT (bvh4_lane.h); null and 0 where there is none.
  const BvhWideNode<4>* bvh4_nodes = nullptr;
  uint32_t bvh4_node_count = 0;

  // A host-only structure, for Accel policies that run on the CPU through a library
  // (EmbreeAccel, renderers/cpu/embree_accel.h: an RTCScene). Opaque here, null elsewhere;
  // device code never reads it.
  const void* host_accel = nullptr;
};

}  // namespace raylab
