// The GPU LBVH build (renderers/cuda/lbvh_build.h): a well-formed tree in BvhAccel's layout,
// every primitive in exactly one leaf whose box is the host's padded box, every child inside its
// parent; and cuda-bvh over it draws cpu-baseline's image.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <vector>

#include "renderers/cuda/device_scene.h"
#include "renderers/cuda/lbvh_build.h"
#include "renderers/scene/bvh_build.h"
#include "renderers/scene/generator.h"
#include "renderers/scene/lbvh_build.h"
#include "tests/support/gpu.h"
#include "tests/support/render_helpers.h"

namespace raylab {
namespace {

using testing::count_non_finite;
using testing::images_agree;
using testing::render_with;
using testing::scene_path;
using testing::small_settings;

bool inside(const BvhNode& in, const BvhNode& out) {
  return in.lo.x >= out.lo.x && in.lo.y >= out.lo.y && in.lo.z >= out.lo.z && in.hi.x <= out.hi.x &&
         in.hi.y <= out.hi.y && in.hi.z <= out.hi.z;
}

void expect_valid_lbvh(const Scene& scene) {
  DeviceScene device;
  device.upload(scene);
  DeviceBvh bvh;
  build_lbvh_on_gpu(device.view(), &bvh);
  const uint32_t n = uint32_t(scene.spheres.size() + scene.triangles.size());
  ASSERT_EQ(bvh.node_count, 2 * n - 1);
  std::vector<BvhNode> nodes(bvh.node_count);
  std::vector<uint32_t> prims(n);
  bvh.nodes.download(nodes.data(), nodes.size());
  bvh.prims.download(prims.data(), prims.size());
  std::vector<int> seen(n, 0), visits(nodes.size(), 0);
  struct Item {
    uint32_t node, depth;
  };
  std::vector<Item> stack{{0, 0}};
  uint32_t deepest = 0;
  while (!stack.empty()) {
    const Item it = stack.back();
    stack.pop_back();
    ASSERT_LT(it.node, nodes.size());
    ++visits[it.node];
    deepest = std::max(deepest, it.depth);
    const BvhNode& node = nodes[it.node];
    if (node.count == 0) {
      ASSERT_LT(node.first + 1, nodes.size());
      for (uint32_t c = node.first; c <= node.first + 1; ++c) {
        EXPECT_TRUE(inside(nodes[c], node)) << "child " << c << " of " << it.node;
        stack.push_back({c, it.depth + 1});
      }
      continue;
    }
    ASSERT_EQ(node.count, 1u);
    ASSERT_LT(node.first, n);
    const uint32_t prim = prims[node.first];
    ASSERT_LT(prim, n);
    ++seen[prim];
    BvhNode box;
    primitive_box(scene, prim, &box.lo, &box.hi);
    EXPECT_TRUE(inside(box, node) && inside(node, box)) << "leaf box of primitive " << prim;
  }
  for (uint32_t p = 0; p < n; ++p) ASSERT_EQ(seen[p], 1) << "primitive " << p;
  for (size_t i = 0; i < visits.size(); ++i) ASSERT_EQ(visits[i], 1) << "node " << i;
  EXPECT_LE(deepest, kLbvhStackSize - 2);
  std::printf("[ lbvh     ] %u primitives: %u nodes, depth %u, GPU build %.3f ms\n", n,
              bvh.node_count, deepest, bvh.build_ms);
  // The host driver runs the same steps: where it did not have to cut the tree at
  // kBvhMaxDepth, both trees are the same, bit for bit.
  LbvhBuildInfo info;
  const Bvh host = build_lbvh(scene, &info);
  if (info.collapsed == 0) {
    ASSERT_EQ(host.nodes.size(), nodes.size());
    EXPECT_EQ(host.prims, prims);
    size_t differing = 0;
    for (size_t i = 0; i < nodes.size(); ++i)
      differing += std::memcmp(&host.nodes[i], &nodes[i], sizeof(BvhNode)) != 0;
    EXPECT_EQ(differing, 0u) << "of " << nodes.size() << " nodes";
  } else {
    std::printf("[ lbvh     ] host tree cut at depth %u (radix depth %u): not compared\n",
                kBvhMaxDepth, info.radix_depth);
  }
}

TEST(LbvhGpu, BenchmarkSceneTreeIsValid) {
  RAYLAB_SKIP_WITHOUT_GPU();
  expect_valid_lbvh(generate_paper_scene(1000, 1));
}

TEST(LbvhGpu, TrianglesAndSpheresTreeIsValid) {
  RAYLAB_SKIP_WITHOUT_GPU();
  expect_valid_lbvh(load_scene_file(scene_path("obj-tetra.json")));
  expect_valid_lbvh(load_scene_file(scene_path("paper-figure1.json")));
}

TEST(LbvhGpu, OnePrimitiveAndCoincidentCentres) {
  RAYLAB_SKIP_WITHOUT_GPU();
  Scene one = generate_paper_scene(0, 1);  // the ground sphere alone
  ASSERT_EQ(one.spheres.size(), 1u);
  expect_valid_lbvh(one);
  Scene same = generate_paper_scene(300, 2);
  for (Vec4f& s : same.spheres) s = {1, 2, 3, s.w};  // every centre in one Morton cell
  expect_valid_lbvh(same);
}

TEST(LbvhGpu, MillionSpheresTreeIsValid) {
  RAYLAB_SKIP_WITHOUT_GPU();
  expect_valid_lbvh(generate_paper_scene(1000000, 1));
}

class LbvhRender : public ::testing::TestWithParam<const char*> {};

// The benchmark scene, or a file under scenes/.
Scene scene_named(const std::string& name) {
  return name == "benchmark" ? generate_paper_scene(1000, 1) : load_scene_file(scene_path(name));
}

TEST_P(LbvhRender, CudaBvhOverTheGpuTreeMatchesCpuBaseline) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Scene scene = scene_named(GetParam());
  const RenderSettings s = small_settings(160, 90, 2, 5);
  setenv("RAYLAB_BVH_BUILDER", "lbvh", 1);
  auto renderer = Registry::instance().get("cuda-bvh").create();
  renderer->prepare(scene, s);
  unsetenv("RAYLAB_BVH_BUILDER");
  EXPECT_EQ(renderer->prepare_stats().accel, "lbvh-gpu");
  Image gpu;
  renderer->render(gpu);
  EXPECT_EQ(count_non_finite(gpu), 0u);
  EXPECT_TRUE(images_agree(gpu, render_with("cpu-baseline", scene, s)));
}

// Leaves of up to 4 primitives (RAYLAB_LBVH_LEAF_SIZE=4): the same hits, so the same image bit
// for bit and the same rays as leaves of one.
TEST_P(LbvhRender, LeavesOfFourDrawTheImageOfLeavesOfOne) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Scene scene = scene_named(GetParam());
  const RenderSettings s = small_settings(160, 90, 2, 5);
  setenv("RAYLAB_BVH_BUILDER", "lbvh", 1);
  auto one = Registry::instance().get("cuda-bvh").create();
  one->prepare(scene, s);
  setenv("RAYLAB_LBVH_LEAF_SIZE", "4", 1);
  auto four = Registry::instance().get("cuda-bvh").create();
  four->prepare(scene, s);
  unsetenv("RAYLAB_LBVH_LEAF_SIZE");
  unsetenv("RAYLAB_BVH_BUILDER");
  EXPECT_NE(four->prepare_stats().kernel.find("leaves 4"), std::string::npos);
  Image a, b;
  const RenderStats ra = one->render(a), rb = four->render(b);
  EXPECT_EQ(testing::bit_differences(a, b), 0u);
  EXPECT_EQ(ra.rays, rb.rays);
}

INSTANTIATE_TEST_SUITE_P(Scenes, LbvhRender,
                         ::testing::Values("benchmark", "paper-figure1.json", "obj-tetra.json",
                                           "hard/shared-edges.json", "hard/tiny-spheres.json",
                                           "hard/glass-sphere.json"),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& ch : n)
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return n;
                         });

}  // namespace
}  // namespace raylab
