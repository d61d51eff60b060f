// The two ways cuda-bvh departs from the recursive tracer, checked on the host where CI runs them:
//   - the weighted iterative walk (Tracer::trace_weighted) gives the recursive trace's colour up
//     to float reassociation, shoots the same rays, and draws the same random numbers;
//   - a tracer compiled for a scene's feature set gives the general tracer's image;
//   - the 4-wide tree traversed one lane a ray (Bvh4LaneAccel, RAYLAB_BVH_WIDTH=4) gives the
//     binary tree's image, bit for bit.
#include <gtest/gtest.h>

#include <type_traits>

#include "renderers/core/bvh.h"
#include "renderers/core/bvh4_lane.h"
#include "renderers/core/tracer.h"
#include "renderers/cpu/bvh4_build.h"
#include "renderers/scene/bvh_build.h"
#include "renderers/scene/generator.h"
#include "tests/support/render_helpers.h"

namespace raylab {
namespace {

using testing::images_agree;
using testing::scene_path;

// Accel: BvhAccelT over the binary tree, or with `wide`, Bvh4LaneAccelT over its collapse.
template <uint32_t Features, PathWalk Walk, bool Wide = false>
Image render_on_host(const Scene& scene, uint32_t width, uint32_t height, uint32_t spp,
                     uint32_t depth, uint64_t* rays) {
  using Accel = std::conditional_t<Wide, Bvh4LaneAccelT<Features>, BvhAccelT<Features>>;
  const Bvh bvh = build_bvh(scene);
  SceneView view = scene.view();
  attach_bvh(view, bvh.view());
  const Bvh4 wide = Wide ? collapse_bvh4(bvh) : Bvh4{};
  view.bvh4_nodes = wide.nodes.data();
  view.bvh4_node_count = uint32_t(wide.nodes.size());
  Image image;
  image.resize(width, height);
  *rays = 0;
  for (uint32_t y = 0; y < height; ++y)
    for (uint32_t x = 0; x < width; ++x) {
      const Vec3f c =
          render_pixel<Fp32, Accel, Features, Walk>(view, width, height, x, y, spp, depth, 5, rays);
      image.pixels[size_t(y) * width + x] = c;
    }
  return image;
}

struct SceneCase {
  const char* name;  // under scenes/, or "benchmark"
  uint32_t depth;
};

Scene load(const SceneCase& c) {
  if (std::string(c.name) == "benchmark") return generate_paper_scene(300, 3);
  return load_scene_file(scene_path(c.name));
}

class PathWalk_ : public ::testing::TestWithParam<SceneCase> {};

TEST_P(PathWalk_, WeightedWalkMatchesRecursionRayForRay) {
  const Scene scene = load(GetParam());
  uint64_t rays_recursive = 0, rays_weighted = 0;
  const Image recursive = render_on_host<kAllFeatures, PathWalk::Recursive>(
      scene, 64, 36, 2, GetParam().depth, &rays_recursive);
  const Image weighted = render_on_host<kAllFeatures, PathWalk::Weighted>(
      scene, 64, 36, 2, GetParam().depth, &rays_weighted);
  EXPECT_EQ(rays_weighted, rays_recursive);
  // Reassociation only: far tighter than the agreement between variants.
  EXPECT_TRUE(images_agree(weighted, recursive, {1e-6, 0.0}));
}

TEST_P(PathWalk_, FourWideTreeDrawsTheBinaryTreesImageBitForBit) {
  const Scene scene = load(GetParam());
  uint64_t rays_binary = 0, rays_wide = 0;
  const Image binary = render_on_host<kAllFeatures, PathWalk::Weighted>(
      scene, 64, 36, 2, GetParam().depth, &rays_binary);
  const Image wide = render_on_host<kAllFeatures, PathWalk::Weighted, true>(
      scene, 64, 36, 2, GetParam().depth, &rays_wide);
  EXPECT_EQ(rays_wide, rays_binary);
  ASSERT_EQ(wide.pixels.size(), binary.pixels.size());
  size_t differing = 0;
  for (size_t i = 0; i < wide.pixels.size(); ++i) {
    const Vec3f a = wide.pixels[i], b = binary.pixels[i];
    differing += (a.x != b.x || a.y != b.y || a.z != b.z) ? 1 : 0;
  }
  EXPECT_EQ(differing, 0u);
}

INSTANTIATE_TEST_SUITE_P(Scenes, PathWalk_,
                         ::testing::Values(SceneCase{"paper-figure1.json", 6},
                                           SceneCase{"obj-tetra.json", 5},
                                           SceneCase{"hard/glass-sphere.json", 8},
                                           SceneCase{"hard/total-internal-reflection.json", 8},
                                           SceneCase{"benchmark", 5}),
                         [](const auto& info) {
                           std::string name = info.param.name;
                           for (char& ch : name)
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return name;
                         });

// The tracer compiled for kSet draws the general tracer's image of a scene kSet covers.
template <uint32_t kSet>
void expect_specialised_draws_general(const Scene& scene, uint32_t spp) {
  ASSERT_TRUE(covers(kSet, scene.features())) << describe_features(scene.features());
  uint64_t rays_general = 0, rays_special = 0;
  const Image general =
      render_on_host<kAllFeatures, PathWalk::Weighted>(scene, 64, 36, spp, 5, &rays_general);
  const Image special =
      render_on_host<kSet, PathWalk::Weighted>(scene, 64, 36, spp, 5, &rays_special);
  EXPECT_EQ(rays_special, rays_general);
  EXPECT_TRUE(images_agree(special, general, {1e-6, 0.0}));
}

TEST(FeatureSpecialisation, SpheresAndMirrorsKernelDrawsTheGeneralImage) {
  expect_specialised_draws_general<kFeatureSpheres | kFeatureReflection | kFeaturePointLight |
                                   kFeatureDirectionalLight | kFeatureAreaLight>(
      generate_paper_scene(300, 3), 2);
}

TEST(FeatureSpecialisation, OpaqueKernelDrawsTheGeneralImageOfATriangleScene) {
  Scene scene = load_scene_file(scene_path("obj-tetra.json"));
  for (Material& m : scene.materials) m.transparency = 0;  // now a scene without refraction
  expect_specialised_draws_general<kAllFeatures & ~kFeatureRefraction>(scene, 1);
}

TEST(FeatureSpecialisation, CoversIsASubsetTest) {
  EXPECT_TRUE(covers(kAllFeatures, kFeatureTriangles | kFeatureRefraction));
  EXPECT_TRUE(covers(kFeatureSpheres | kFeatureReflection, kFeatureSpheres));
  EXPECT_FALSE(covers(kFeatureSpheres | kFeatureReflection, kFeatureSpheres | kFeatureTriangles));
  EXPECT_TRUE(covers(kFeatureSpheres, 0));
}

}  // namespace
}  // namespace raylab
