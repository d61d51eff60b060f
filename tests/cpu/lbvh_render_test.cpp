// The LBVH (renderers/scene/lbvh_build.h) under the shared tracer: BvhAccel traverses it as it
// traverses the SAH BVH, so the image is cpu-bvh's (BvhAccel returns BruteForce's hits over any
// valid tree) and within the fp32 tolerance of the reference.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "renderers/cpu/cpu_renderer.h"
#include "renderers/scene/generator.h"
#include "renderers/scene/lbvh_build.h"
#include "tests/support/render_helpers.h"

namespace raylab {

// BvhAccel's traversal over a tree from build_lbvh: a CPU renderer for it, for these tests only.
struct LbvhAccel : BvhAccel {};

template <>
struct AccelStructure<LbvhAccel> {
  Bvh bvh;

  void build(const Scene& scene, SceneView& view) {
    NvtxRange range("lbvh build");
    bvh = build_lbvh(scene);
    attach_bvh(view, bvh.view());
  }
  PrepareStats stats() const {
    PrepareStats s;
    s.accel = "lbvh-cpu";
    s.accel_build_ms = bvh.build_ms;
    s.accel_nodes = bvh.nodes.size();
    return s;
  }
};

namespace {

using testing::bit_differences;
using testing::count_non_finite;
using testing::images_agree;
using testing::render_with;
using testing::scene_path;
using testing::small_settings;

Image render_lbvh(const Scene& scene, const RenderSettings& s, RenderStats* stats = nullptr,
                  double* build_ms = nullptr) {
  CpuRenderer<Fp32, CpuThreading::OpenMP, LbvhAccel> renderer("cpu-lbvh");
  renderer.prepare(scene, s);
  Image image;
  const RenderStats st = renderer.render(image);
  if (stats) *stats = st;
  if (build_ms) *build_ms = renderer.accel_build_ms();
  return image;
}

// Against cpu-bvh: bit-identical; against the reference: within images_agree where cpu-bvh is
// (`against_reference`; obj-tetra's coincident cube bottom and ground speckle every fp32
// variant, see embree_variants_test.cpp).
void expect_same_as_sah(const std::string& label, const Scene& scene, const RenderSettings& s,
                        bool against_reference = true) {
  const Image lbvh = render_lbvh(scene, s);
  const Image sah = render_with("cpu-bvh", scene, s);
  ASSERT_EQ(lbvh.pixels.size(), sah.pixels.size());
  EXPECT_EQ(count_non_finite(lbvh), 0u) << label;
  const uint64_t diff = bit_differences(lbvh, sah);
  std::printf("[ cpu-lbvh ] %s: %llu of %zu pixels not bit-identical to cpu-bvh\n", label.c_str(),
              (unsigned long long)diff, lbvh.pixels.size());
  EXPECT_EQ(diff, 0u) << label;
  if (against_reference) {
    EXPECT_TRUE(images_agree(lbvh, render_with("reference", scene, s))) << label;
  }
}

TEST(LbvhRender, Figure1IsTheSahImage) {
  expect_same_as_sah("paper-figure1", load_scene_file(scene_path("paper-figure1.json")),
                     small_settings(128, 72, 2, 3));
}

TEST(LbvhRender, BenchmarkSceneIsTheSahImage) {
  expect_same_as_sah("paper-benchmark", load_scene_file(scene_path("paper-benchmark.json")),
                     small_settings(64, 36, 2, 5));
}

TEST(LbvhRender, TriangleScenesAreTheSahImage) {
  expect_same_as_sah("obj-tetra", load_scene_file(scene_path("obj-tetra.json")),
                     small_settings(96, 54, 1, 5), false);
  expect_same_as_sah("shared-edges", load_scene_file(scene_path("hard/shared-edges.json")),
                     small_settings(160, 90, 1, 8));
}

// The LBVH's speed beside the SAH tree's: reported, not asserted.
TEST(LbvhRender, SpeedBesideTheSahBvhIsReported) {
  const Scene scene = generate_paper_scene(100000, 1);
  const RenderSettings s = small_settings(160, 90, 1, 5);
  RenderStats lbvh_stats, sah_stats;
  double build_ms = 0;
  const Image a = render_lbvh(scene, s, &lbvh_stats, &build_ms);
  CpuRenderer<Fp32, CpuThreading::OpenMP, BvhAccel> sah("cpu-bvh");
  sah.prepare(scene, s);
  Image b;
  sah_stats = sah.render(b);
  EXPECT_EQ(bit_differences(a, b), 0u);
  std::printf(
      "[ cpu-lbvh ] 100k spheres 160x90, 1 spp, depth 5: LBVH build %.1f ms, render %.1f ms; "
      "SAH build %.1f ms, render %.1f ms\n",
      build_ms, lbvh_stats.render_ms, sah.accel_build_ms(), sah_stats.render_ms);
}

}  // namespace
}  // namespace raylab
