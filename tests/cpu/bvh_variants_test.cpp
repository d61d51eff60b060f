// cpu-bvh against cpu-omp (the same tracer over brute force), and the BVH reference against a
// brute-force fp64 render: the BVH must not change the image. cpu-bvh runs a wide BVH
// (renderers/cpu/bvh4.h: 8-wide AVX2 where the CPU has it, else 4-wide SSE; RAYLAB_CPU_BVH
// picks bvh8, bvh4 or the binary bvh2); each must give cpu-omp's image bit for bit, with the
// tracer compiled for the scene's feature set.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "renderers/cpu/cpu_renderer.h"
#include "renderers/scene/generator.h"
#include "tests/support/render_helpers.h"

namespace raylab {
namespace {

using testing::bit_differences;
using testing::count_non_finite;
using testing::images_agree;
using testing::render_with;
using testing::scene_path;
using testing::small_settings;

// RAYLAB_CPU_BVH for the life of one object (cpu-bvh reads it when a renderer is made).
class TreeChoice {
 public:
  explicit TreeChoice(const char* tree) {
    if (const char* v = getenv("RAYLAB_CPU_BVH")) saved_ = v, had_ = true;
    setenv("RAYLAB_CPU_BVH", tree, 1);
  }
  ~TreeChoice() {
    if (had_)
      setenv("RAYLAB_CPU_BVH", saved_.c_str(), 1);
    else
      unsetenv("RAYLAB_CPU_BVH");
  }

 private:
  std::string saved_;
  bool had_ = false;
};

// cpu-bvh's image against cpu-omp's, over both trees: bit-identical (the BVHs return
// BruteForce's hits exactly, the specialised tracer does the general one's arithmetic, and the
// walk is the same recursion), so within images_agree too.
void expect_same_as_omp(const std::string& label, const Scene& scene, const RenderSettings& s) {
  const Image omp = render_with("cpu-omp", scene, s);
  std::vector<const char*> trees = {"bvh4", "bvh2"};
  if (cpu_has_avx2()) trees.push_back("bvh8");
  for (const char* tree : trees) {
    const TreeChoice choice(tree);
    const Image bvh = render_with("cpu-bvh", scene, s);
    ASSERT_EQ(omp.pixels.size(), bvh.pixels.size());
    EXPECT_EQ(count_non_finite(bvh), 0u) << label << " " << tree;
    EXPECT_TRUE(images_agree(bvh, omp)) << label << " " << tree;
    const uint64_t diff = bit_differences(bvh, omp);
    std::printf("[ cpu-bvh  ] %s, %s: %llu of %zu pixels not bit-identical to cpu-omp\n",
                label.c_str(), tree, (unsigned long long)diff, bvh.pixels.size());
    EXPECT_EQ(diff, 0u) << label << " " << tree;
  }
}

// What prepare() reports: the tree and the feature set of the tracer it picked.
PrepareStats prepared(const char* tree, const Scene& scene) {
  const TreeChoice choice(tree);
  auto renderer = Registry::instance().get("cpu-bvh").create();
  renderer->prepare(scene, small_settings(8, 8));
  return renderer->prepare_stats();
}

TEST(CpuBvh, Figure1MatchesCpuOmp) {
  expect_same_as_omp("paper-figure1", load_scene_file(scene_path("paper-figure1.json")),
                     small_settings(128, 72, 2, 3));
}

TEST(CpuBvh, BenchmarkSceneMatchesCpuOmp) {
  expect_same_as_omp("benchmark 1000 spheres", generate_paper_scene(1000, 1),
                     small_settings(64, 36, 2, 5));
}

TEST(CpuBvh, ObjTetraMatchesCpuOmp) {
  expect_same_as_omp("obj-tetra", load_scene_file(scene_path("obj-tetra.json")),
                     small_settings(96, 54, 1, 5));
}

TEST(CpuBvh, HardScenesMatchCpuOmp) {
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(scene_path("hard")))
    if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  ASSERT_FALSE(files.empty());
  for (const auto& f : files)
    expect_same_as_omp(f.stem().string(), load_scene_file(f.string()),
                       small_settings(160, 90, 1, 8));
}

TEST(CpuBvh, FeatureSetIsTheSmallestThatCovers) {
  // The paper's benchmark: spheres, mirrors, area lights.
  const Scene bench = generate_paper_scene(1000, 1);
  EXPECT_EQ(specialised_feature_set(bench.features()), kSpheresMirrors)
      << describe_features(bench.features());
  // Glass spheres: refraction, no triangles.
  const Scene glass = load_scene_file(scene_path("hard/glass-sphere.json"));
  ASSERT_TRUE(glass.features() & kFeatureRefraction);
  ASSERT_FALSE(glass.features() & kFeatureTriangles);
  EXPECT_EQ(specialised_feature_set(glass.features()), kSpheresAll);
  // Triangles without refraction, then with it.
  Scene tetra = load_scene_file(scene_path("obj-tetra.json"));
  ASSERT_TRUE(tetra.features() & kFeatureTriangles);
  const uint32_t with_refraction = specialised_feature_set(tetra.features() | kFeatureRefraction);
  EXPECT_EQ(with_refraction, kAllFeatures);
  for (Material& m : tetra.materials) m.transparency = 0;
  EXPECT_EQ(specialised_feature_set(tetra.features()), kOpaqueAll);
  // Each set covers what it is picked for, and no smaller set does.
  for (uint32_t used : {0u, uint32_t(kFeatureSpheres), bench.features(), glass.features(),
                        tetra.features(), kAllFeatures}) {
    const uint32_t set = specialised_feature_set(used);
    EXPECT_TRUE(covers(set, used));
    for (uint32_t smaller : kSpecialisedFeatureSets) {
      if (smaller == set) break;
      EXPECT_FALSE(covers(smaller, used)) << describe_features(used);
    }
  }
  EXPECT_EQ(specialised_feature_set(0), kSpheresMirrors);
}

TEST(CpuBvh, PrepareNamesTheTreeAndTheKernel) {
  const Scene bench = generate_paper_scene(200, 1);
  const PrepareStats wide = prepared("bvh4", bench);
  EXPECT_EQ(wide.accel, "sah-cpu-4wide-sse");
  EXPECT_EQ(wide.kernel,
            "render_pixel<" + describe_features(kSpheresMirrors) + ">, recursive walk");
  EXPECT_GT(wide.accel_nodes, 0u);
  const PrepareStats chosen = prepared("auto", bench);
  EXPECT_EQ(chosen.accel, cpu_has_avx2() ? "sah-cpu-8wide-avx2" : "sah-cpu-4wide-sse");
  if (cpu_has_avx2()) {
    const PrepareStats eight = prepared("bvh8", bench);
    EXPECT_EQ(eight.accel, "sah-cpu-8wide-avx2");
    EXPECT_LT(eight.accel_nodes, wide.accel_nodes);
    EXPECT_EQ(eight.kernel, wide.kernel);
  }
  const PrepareStats binary = prepared("bvh2", bench);
  EXPECT_EQ(binary.accel, "sah-cpu");
  EXPECT_EQ(binary.kernel, wide.kernel);
  EXPECT_GT(binary.accel_nodes, 3 * wide.accel_nodes);
  const PrepareStats glass =
      prepared("bvh4", load_scene_file(scene_path("hard/glass-sphere.json")));
  EXPECT_EQ(glass.kernel, "render_pixel<" + describe_features(kSpheresAll) + ">, recursive walk");
  const Scene tetra = load_scene_file(scene_path("obj-tetra.json"));
  ASSERT_TRUE(tetra.features() & kFeatureTriangles);
  const uint32_t set = specialised_feature_set(tetra.features());
  EXPECT_EQ(prepared("bvh4", tetra).kernel,
            "render_pixel<" +
                (set == kAllFeatures ? std::string("all features") : describe_features(set)) +
                ">, recursive walk");
}

// The speed-up is reported, not asserted: timings on a shared 2-core machine are noisy.
TEST(CpuBvh, SpeedUpOverCpuOmpOnTheBenchmarkScene) {
  const Scene scene = generate_paper_scene(1000, 1);
  const RenderSettings s = small_settings(160, 90, 1, 5);
  RenderStats omp, bvh;
  const Image a = render_with("cpu-omp", scene, s, &omp);
  const Image b = render_with("cpu-bvh", scene, s, &bvh);
  EXPECT_TRUE(images_agree(b, a));
  CpuRenderer<Fp32, CpuThreading::OpenMP, BvhAccel> renderer("cpu-bvh");
  renderer.prepare(scene, s);
  std::printf(
      "[ cpu-bvh  ] benchmark scene 160x90, 1 spp, depth 5: cpu-omp %.1f ms, cpu-bvh %.1f ms "
      "(build %.2f ms, %zu nodes, depth %u): speed-up %.1fx\n",
      omp.render_ms, bvh.render_ms, renderer.accel_build_ms(), renderer.bvh().nodes.size(),
      renderer.bvh().depth, omp.render_ms / bvh.render_ms);
  RecordProperty("speedup_160x90", std::to_string(omp.render_ms / bvh.render_ms));
}

// The fp64 reference over brute force, the ground truth the BVH reference must reproduce.
Image brute_force_reference(const Scene& scene, const RenderSettings& s) {
  CpuRenderer<Fp64, CpuThreading::OpenMP, BruteForce> renderer("reference-brute-force");
  renderer.prepare(scene, s);
  Image image;
  renderer.render(image);
  return image;
}

void expect_reference_is_brute_force(const std::string& label, const Scene& scene,
                                     const RenderSettings& s) {
  const Image brute = brute_force_reference(scene, s);
  const Image reference = render_with("reference", scene, s);
  const uint64_t diff = bit_differences(reference, brute);
  std::printf("[ reference] %s: %llu of %zu pixels not bit-identical to brute force\n",
              label.c_str(), (unsigned long long)diff, brute.pixels.size());
  EXPECT_EQ(diff, 0u) << label;
}

TEST(ReferenceBvh, Figure1IsBruteForce) {
  expect_reference_is_brute_force("paper-figure1",
                                  load_scene_file(scene_path("paper-figure1.json")),
                                  small_settings(96, 54, 1, 3));
}

TEST(ReferenceBvh, BenchmarkSceneIsBruteForce) {
  expect_reference_is_brute_force("benchmark 1000 spheres", generate_paper_scene(1000, 1),
                                  small_settings(48, 27, 1, 5));
}

TEST(ReferenceBvh, HardScenesAreBruteForce) {
  for (const auto& e : std::filesystem::directory_iterator(scene_path("hard")))
    if (e.path().extension() == ".json")
      expect_reference_is_brute_force(e.path().stem().string(), load_scene_file(e.path().string()),
                                      small_settings(80, 45, 1, 8));
  expect_reference_is_brute_force("obj-tetra", load_scene_file(scene_path("obj-tetra.json")),
                                  small_settings(80, 45, 1, 5));
}

}  // namespace
}  // namespace raylab
