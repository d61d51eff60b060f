// The CPU variants against each other and against the fp64 reference on the paper's scenes.
#include <gtest/gtest.h>

#include "renderers/scene/generator.h"
#include "tests/support/render_helpers.h"

namespace raylab {
namespace {

using testing::images_agree;
using testing::render_with;
using testing::scene_path;
using testing::small_settings;

TEST(CpuVariants, BaselineAndOmpAreBitIdentical) {
  const Scene scene = load_scene_file(scene_path("paper-figure1.json"));
  const RenderSettings s = small_settings(96, 54, 2, 3);
  const Image a = render_with("cpu-baseline", scene, s);
  RenderSettings threaded = s;
  threaded.threads = 2;
  const Image b = render_with("cpu-omp", scene, threaded);
  ASSERT_EQ(a.pixels.size(), b.pixels.size());
  for (size_t i = 0; i < a.pixels.size(); ++i) {
    ASSERT_EQ(a.pixels[i].x, b.pixels[i].x) << "pixel " << i;
    ASSERT_EQ(a.pixels[i].y, b.pixels[i].y) << "pixel " << i;
    ASSERT_EQ(a.pixels[i].z, b.pixels[i].z) << "pixel " << i;
  }
}

TEST(CpuVariants, Figure1MatchesReference) {
  const Scene scene = load_scene_file(scene_path("paper-figure1.json"));
  const RenderSettings s = small_settings(128, 72, 1, 3);
  const Image reference = render_with("reference", scene, s);
  EXPECT_TRUE(images_agree(render_with("cpu-omp", scene, s), reference));
}

TEST(CpuVariants, BenchmarkSceneMatchesReference) {
  const Scene scene = generate_paper_scene(1000, 1);
  const RenderSettings s = small_settings(64, 36, 2, 5);
  const Image reference = render_with("reference", scene, s);
  EXPECT_TRUE(images_agree(render_with("cpu-omp", scene, s), reference));
}

TEST(CpuVariants, SameSeedSameImageDifferentSeedDifferentImage) {
  const Scene scene = load_scene_file(scene_path("paper-figure1.json"));
  const RenderSettings s = small_settings(48, 27, 4, 3, 11);
  const Image a = render_with("cpu-omp", scene, s);
  const Image b = render_with("cpu-omp", scene, s);
  EXPECT_EQ(compare_images(a, b).max_abs, 0.0);
  RenderSettings other = s;
  other.seed = 12;
  EXPECT_GT(compare_images(render_with("cpu-omp", scene, other), a).max_abs, 0.0);
}

TEST(CpuVariants, RayCountIsReported) {
  const Scene scene = load_scene_file(scene_path("paper-figure1.json"));
  RenderStats stats;
  render_with("cpu-baseline", scene, small_settings(32, 18, 1, 1), &stats);
  // Depth 1: one camera ray per pixel plus shadow rays.
  EXPECT_GE(stats.rays, 32u * 18u);
  EXPECT_GT(stats.render_ms, 0.0);
}

TEST(CpuVariants, RefusesDepthBeyondItsLimit) {
  const Scene scene = load_scene_file(scene_path("paper-figure1.json"));
  EXPECT_THROW(render_with("cpu-baseline", scene, small_settings(8, 8, 1, 31)), UnsupportedScene);
}

}  // namespace
}  // namespace raylab
