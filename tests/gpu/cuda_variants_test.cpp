// The paper's CUDA variants against cpu-baseline: same scene, same seed, same random numbers,
// so the images agree up to float rounding (FMA contraction and the fp64 leaks included).
#include <gtest/gtest.h>

#include <cstdlib>
#include <utility>

#include "renderers/scene/generator.h"
#include "tests/support/gpu.h"
#include "tests/support/hard_cases.h"
#include "tests/support/render_helpers.h"

namespace raylab {
namespace {

using testing::count_non_finite;
using testing::images_agree;
using testing::render_with;
using testing::scene_path;
using testing::small_settings;

struct Case {
  const char* variant;
  const char* scene;  // file under scenes/, or "benchmark" for the generated paper scene
  uint32_t depth, spp;
};

void PrintTo(const Case& c, std::ostream* os) {
  *os << c.variant << " on " << c.scene << ", depth " << c.depth << ", " << c.spp << " spp";
}

Scene load(const std::string& name) {
  if (name == "benchmark") return generate_paper_scene(1000, 1);
  return load_scene_file(scene_path(name));
}

class CudaAgreement : public ::testing::TestWithParam<Case> {};

TEST_P(CudaAgreement, MatchesCpuBaseline) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Case c = GetParam();
  const Scene scene = load(c.scene);
  const RenderSettings s = small_settings(160, 90, c.spp, c.depth);
  RenderStats stats;
  const Image gpu = render_with(c.variant, scene, s, &stats);
  const Image cpu = render_with("cpu-baseline", scene, s);
  EXPECT_EQ(count_non_finite(gpu), 0u);
  EXPECT_TRUE(images_agree(gpu, cpu));
  EXPECT_GT(stats.kernel_ms, 0.0);
  EXPECT_GT(stats.rays, uint64_t(160 * 90));
}

std::vector<Case> cases() {
  std::vector<Case> list;
  for (const char* v : {"cuda-baseline", "cuda-fixed", "cuda-iterative", "cuda-shared", "cuda-bvh",
                        "cuda-bvh-general"}) {
    list.push_back({v, "paper-figure1.json", 3, 1});
    // Several samples at depth 3 and more: where CUDA 13.0 miscompiled cuda-fixed (issue 5).
    list.push_back({v, "paper-figure1.json", 5, 3});
    list.push_back({v, "benchmark", 5, 2});
    list.push_back({v, "benchmark", 3, 3});
    list.push_back({v, "obj-tetra.json", 5, 1});
    for (const char* hard : {"hard/glass-sphere.json", "hard/total-internal-reflection.json",
                             "hard/camera-inside-sphere.json", "hard/grazing-ground.json",
                             "hard/tiny-spheres.json", "hard/shared-edges.json"})
      list.push_back({v, hard, 6, 1});
    // The spawning cases, against cpu-baseline too (SpawningCase below holds them to what the
    // geometry says).
    for (const char* hard :
         {"hard/coplanar-1e3.json", "hard/coplanar-1e4.json", "hard/coplanar-1e5.json",
          "hard/coincident-card.json", "hard/back-to-back.json", "hard/touching-spheres.json",
          "hard/overlapping-spheres.json", "hard/light-on-surface.json"})
      list.push_back({v, hard, 3, 1});
  }
  return list;
}

INSTANTIATE_TEST_SUITE_P(PaperVariants, CudaAgreement, ::testing::ValuesIn(cases()),
                         [](const auto& info) {
                           std::string name = std::string(info.param.variant) + "_" +
                                              info.param.scene + "_d" +
                                              std::to_string(info.param.depth) + "_spp" +
                                              std::to_string(info.param.spp);
                           for (char& ch : name)
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return name;
                         });

// Every CUDA variant, cuda-reference included, on every spawning case of the CPU tests
// (tests/support/hard_cases.h): the same spawning rules on the device, the same criteria.
class SpawningCase
    : public ::testing::TestWithParam<std::tuple<std::string, testing::SpawningCase>> {};

TEST_P(SpawningCase, ImageIsWhatTheGeometrySays) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const auto& [variant, c] = GetParam();
  testing::expect_spawning_case(variant, c);
}

INSTANTIATE_TEST_SUITE_P(Scenes, SpawningCase,
                         ::testing::Combine(::testing::Values("cuda-baseline", "cuda-fixed",
                                                              "cuda-iterative", "cuda-shared",
                                                              "cuda-bvh", "cuda-bvh-general",
                                                              "cuda-reference"),
                                            ::testing::ValuesIn(testing::kSpawningCases)),
                         [](const auto& info) {
                           std::string name =
                               std::get<0>(info.param) + "_" + std::get<1>(info.param).name;
                           for (char& ch : name)
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return name;
                         });

// At its own odd resolution the centre pixel's ray meets the floor exactly at a point light:
// finite, and nothing from that light (tests/cpu/hard_cases_test.cpp has the CPU side).
TEST(CudaVariants, LightOnTheSurfaceAtTheCentrePixel) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Scene scene = testing::hard_scene("light-on-surface");
  const uint32_t w = scene.camera.width, h = scene.camera.height;
  const testing::OracleImage& oracle = testing::hard_case_oracle("light-on-surface", w, h);
  for (const char* v : {"cuda-baseline", "cuda-fixed", "cuda-iterative", "cuda-shared", "cuda-bvh",
                        "cuda-bvh-general", "cuda-reference"}) {
    SCOPED_TRACE(v);
    const Image image = render_with(v, scene, small_settings(w, h, 1, 1));
    EXPECT_EQ(count_non_finite(image), 0u);
    EXPECT_TRUE(testing::matches_oracle(image, oracle));
  }
}

TEST(CudaVariants, RecursiveVariantsMatchEachOtherClosely) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Scene scene = load_scene_file(scene_path("paper-figure1.json"));
  const RenderSettings s = small_settings(160, 90, 1, 3);
  const Image fixed = render_with("cuda-fixed", scene, s);
  EXPECT_TRUE(images_agree(render_with("cuda-iterative", scene, s), fixed));
  EXPECT_TRUE(images_agree(render_with("cuda-shared", scene, s), fixed));
}

TEST(CudaBvh, PicksTheKernelOfTheScenesFeaturesAndDrawsWhatTheGeneralOneDraws) {
  RAYLAB_SKIP_WITHOUT_GPU();
  for (const char* name : {"benchmark", "paper-figure1.json", "obj-tetra.json"}) {
    SCOPED_TRACE(name);
    const Scene scene = load(name);
    const RenderSettings s = small_settings(96, 54, 2, 5);
    auto renderer = Registry::instance().get("cuda-bvh").create();
    renderer->prepare(scene, s);
    const PrepareStats prepared = renderer->prepare_stats();
    EXPECT_EQ(prepared.accel, "sah-cpu");
    EXPECT_GE(prepared.accel_build_ms, 0.0);
    EXPECT_GT(prepared.accel_nodes, 0u);
    if (std::string(name) == "benchmark") {
      // Spheres, mirrors and area lights: neither triangle nor refraction code.
      EXPECT_EQ(prepared.kernel.find("triangles"), std::string::npos) << prepared.kernel;
      EXPECT_EQ(prepared.kernel.find("refraction"), std::string::npos) << prepared.kernel;
    }
    Image specialised;
    renderer->render(specialised);
    EXPECT_TRUE(images_agree(specialised, render_with("cuda-bvh-general", scene, s)));
  }
}

// Persistent warps (the default) and static tiles run the same per-pixel code in another
// order: the same image, bit for bit, and the same ray count.
TEST(CudaBvh, PersistentAndStaticTilesDrawTheSameImage) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Scene scene = load("benchmark");
  const RenderSettings s = small_settings(100, 60, 2, 5);  // partial tiles at both edges
  auto persistent = Registry::instance().get("cuda-bvh").create();
  persistent->prepare(scene, s);
  EXPECT_NE(persistent->prepare_stats().kernel.find("persistent"), std::string::npos);
  Image a;
  const RenderStats ra = persistent->render(a);
  setenv("RAYLAB_BVH_PERSISTENT", "0", 1);
  auto tiles = Registry::instance().get("cuda-bvh").create();
  tiles->prepare(scene, s);
  unsetenv("RAYLAB_BVH_PERSISTENT");
  EXPECT_EQ(tiles->prepare_stats().kernel.find("persistent"), std::string::npos);
  Image b;
  const RenderStats rb = tiles->render(b);
  EXPECT_EQ(testing::bit_differences(a, b), 0u);
  EXPECT_EQ(ra.rays, rb.rays);
}

// The 4-wide tree (RAYLAB_BVH_WIDTH=4) finds the binary tree's hits exactly (bvh4_lane.h), so
// it draws the binary tree's image bit for bit with the same rays, in the specialised kernel
// and in the general one; the occupancy knob's kernels likewise. A width or a knob a scene's
// kernel was not compiled for is refused, naming it.
TEST(CudaBvh, FourWideTreeAndRegisterBudgetsDrawTheBinaryTreesImage) {
  RAYLAB_SKIP_WITHOUT_GPU();
  for (const char* variant : {"cuda-bvh", "cuda-bvh-general"}) {
    SCOPED_TRACE(variant);
    const Scene scene = load("benchmark");
    const RenderSettings s = small_settings(100, 60, 2, 5);
    auto binary = Registry::instance().get(variant).create();
    binary->prepare(scene, s);
    Image a;
    const RenderStats ra = binary->render(a);
    setenv("RAYLAB_BVH_WIDTH", "4", 1);
    auto wide = Registry::instance().get(variant).create();
    wide->prepare(scene, s);
    unsetenv("RAYLAB_BVH_WIDTH");
    EXPECT_EQ(wide->prepare_stats().accel, "sah-cpu-4wide");
    EXPECT_NE(wide->prepare_stats().kernel.find("4-wide"), std::string::npos);
    Image b;
    const RenderStats rb = wide->render(b);
    EXPECT_EQ(testing::bit_differences(a, b), 0u);
    EXPECT_EQ(ra.rays, rb.rays);
    if (std::string(variant) != "cuda-bvh") continue;
    for (const char* blocks : {"0", "1", "6", "8"}) {
      SCOPED_TRACE(blocks);
      setenv("RAYLAB_BVH_MIN_BLOCKS", blocks, 1);
      auto budget = Registry::instance().get(variant).create();
      budget->prepare(scene, s);
      unsetenv("RAYLAB_BVH_MIN_BLOCKS");
      Image c;
      budget->render(c);
      EXPECT_EQ(testing::bit_differences(a, c), 0u);
    }
  }
  const Scene glass = load_scene_file(scene_path("hard/glass-sphere.json"));
  for (const auto& [knob, value] :
       {std::pair{"RAYLAB_BVH_WIDTH", "3"}, std::pair{"RAYLAB_BVH_MIN_BLOCKS", "5"},
        std::pair{"RAYLAB_BVH_MIN_BLOCKS", "four"}}) {
    setenv(knob, value, 1);
    auto r = Registry::instance().get("cuda-bvh").create();
    try {
      r->prepare(glass, small_settings(16, 16, 1, 3));
      ADD_FAILURE() << knob << "=" << value << " was accepted";
    } catch (const UnsupportedScene& e) {
      EXPECT_NE(std::string(e.what()).find(knob), std::string::npos) << e.what();
    }
    unsetenv(knob);
  }
}

// cuda-iterative's scene-argument experiment (RAYLAB_ITERATIVE_SCENE): the kernel parameter and
// its 10-block register budget run the pointer kernel's code, so its image, bit for bit, with
// the same rays; at depth 5 with several samples, where cuda_fixed.cu's miscompile showed.
TEST(CudaVariants, IterativeSceneArgumentsDrawTheSameImage) {
  RAYLAB_SKIP_WITHOUT_GPU();
  for (const char* name : {"benchmark", "paper-figure1.json"}) {
    SCOPED_TRACE(name);
    const Scene scene = load(name);
    const RenderSettings s = small_settings(96, 54, 3, 5);
    auto pointer = Registry::instance().get("cuda-iterative").create();
    pointer->prepare(scene, s);
    Image a;
    const RenderStats ra = pointer->render(a);
    for (const char* choice : {"value", "value-10-blocks"}) {
      SCOPED_TRACE(choice);
      setenv("RAYLAB_ITERATIVE_SCENE", choice, 1);
      auto other = Registry::instance().get("cuda-iterative").create();
      other->prepare(scene, s);
      unsetenv("RAYLAB_ITERATIVE_SCENE");
      Image b;
      const RenderStats rb = other->render(b);
      EXPECT_EQ(testing::bit_differences(a, b), 0u);
      EXPECT_EQ(ra.rays, rb.rays);
    }
  }
  setenv("RAYLAB_ITERATIVE_SCENE", "value", 1);
  auto at_depth_3 = Registry::instance().get("cuda-iterative").create();
  EXPECT_THROW(at_depth_3->prepare(load("benchmark"), small_settings(16, 16, 1, 3)),
               UnsupportedScene);
  unsetenv("RAYLAB_ITERATIVE_SCENE");
}

TEST(CudaVariants, IterativeRefusesDepthItWasNotCompiledFor) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Scene scene = load_scene_file(scene_path("paper-figure1.json"));
  try {
    render_with("cuda-iterative", scene, small_settings(16, 16, 1, 11));
    FAIL() << "expected a refusal";
  } catch (const UnsupportedScene& e) {
    EXPECT_NE(std::string(e.what()).find("depth"), std::string::npos) << e.what();
  }
}

TEST(CudaVariants, SharedRefusesASceneLargerThanSharedMemoryWithTheSizes) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Scene scene = generate_paper_scene(5000, 1);  // 5000 x (16 + 4 + 64) B > 227 KiB
  try {
    render_with("cuda-shared", scene, small_settings(16, 16, 1, 2));
    FAIL() << "expected a refusal";
  } catch (const UnsupportedScene& e) {
    EXPECT_NE(std::string(e.what()).find("bytes of shared memory"), std::string::npos) << e.what();
  }
}

TEST(CudaVariants, DeepRecursionWorksOrFailsClearly) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Scene scene = load_scene_file(scene_path("hard/glass-sphere.json"));
  const RenderSettings s = small_settings(64, 36, 1, 16);
  const Image gpu = render_with("cuda-fixed", scene, s);
  EXPECT_TRUE(images_agree(gpu, render_with("cpu-baseline", scene, s)));
}

}  // namespace
}  // namespace raylab
