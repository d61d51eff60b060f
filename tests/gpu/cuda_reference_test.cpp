// cuda-reference against reference, compared in double (Renderer::last_frame_fp64): every pixel
// within 1e-9 relative per channel, except pixels where a fused multiply-add (or CUDA's pow)
// flipped a discrete decision, a shadow ray grazing a silhouette; those must stay under 0.01% of
// the pixels. Both numbers are printed per scene: the largest relative difference among the
// agreeing pixels, and the share of pixels beyond 1e-9.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "renderers/scene/generator.h"
#include "tests/support/gpu.h"
#include "tests/support/render_helpers.h"

namespace raylab {
namespace {

using testing::scene_path;
using testing::small_settings;

constexpr double kRelative = 1e-9;
constexpr double kFlippedShare = 1e-4;

struct Fp64Frame {
  Image image;
  std::vector<Vec3d> fp64;
  RenderStats stats;
};

Fp64Frame render_fp64(const std::string& variant, const Scene& scene, const RenderSettings& s) {
  const VariantInfo& info = Registry::instance().get(variant);
  check_supported(info, scene, s);
  auto renderer = info.create();
  renderer->prepare(scene, s);
  Fp64Frame f;
  f.stats = renderer->render(f.image);
  const std::vector<Vec3d>* fp64 = renderer->last_frame_fp64();
  EXPECT_NE(fp64, nullptr) << variant << " keeps no fp64 frame";
  if (fp64) f.fp64 = *fp64;
  return f;
}

double relative_difference(double a, double b) {
  const double scale = std::max(std::fabs(a), std::fabs(b));
  return scale == 0 ? 0 : std::fabs(a - b) / scale;
}

struct Agreement {
  uint64_t pixels = 0, flipped = 0;
  double worst_agreeing = 0;
};

Agreement compare(const std::vector<Vec3d>& a, const std::vector<Vec3d>& b) {
  Agreement g;
  EXPECT_EQ(a.size(), b.size());
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    const double r =
        std::max({relative_difference(a[i].x, b[i].x), relative_difference(a[i].y, b[i].y),
                  relative_difference(a[i].z, b[i].z)});
    ++g.pixels;
    if (!(r <= kRelative))
      ++g.flipped;
    else
      g.worst_agreeing = std::max(g.worst_agreeing, r);
  }
  return g;
}

struct Case {
  const char* scene;  // under scenes/, or "benchmark"
  uint32_t width, height, spp, depth;
};

TEST(CudaReference, DrawsTheReferenceImageInDouble) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Case cases[] = {
      {"benchmark", 320, 180, 2, 5},
      {"paper-figure1.json", 320, 180, 2, 5},
      {"obj-tetra.json", 320, 180, 1, 5},
      {"hard/glass-sphere.json", 160, 90, 1, 8},
      {"hard/total-internal-reflection.json", 160, 90, 1, 8},
      {"hard/grazing-ground.json", 160, 90, 1, 6},
      {"hard/far-from-origin.json", 160, 90, 1, 6},
      {"hard/shared-edges.json", 160, 90, 1, 6},
      {"hard/coplanar-1e5.json", 160, 90, 1, 3},
      {"hard/coincident-card.json", 160, 90, 1, 3},
      {"hard/touching-spheres.json", 160, 90, 1, 3},
      {"hard/overlapping-spheres.json", 160, 90, 1, 3},
      {"hard/light-on-surface.json", 160, 90, 1, 3},
  };
  Agreement total;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.scene);
    const Scene scene = std::string(c.scene) == "benchmark" ? generate_paper_scene(1000, 1)
                                                            : load_scene_file(scene_path(c.scene));
    const RenderSettings s = small_settings(c.width, c.height, c.spp, c.depth);
    const Fp64Frame gpu = render_fp64("cuda-reference", scene, s);
    const Fp64Frame cpu = render_fp64("reference", scene, s);
    const Agreement g = compare(gpu.fp64, cpu.fp64);
    std::printf(
        "[cuda-ref ] %-36s %ux%u, %u spp, depth %u: largest relative difference %.3g in %llu "
        "agreeing pixels; %llu beyond 1e-9 (%.4f%%); rays %llu vs %llu; %.1f ms vs %.1f ms\n",
        c.scene, c.width, c.height, c.spp, c.depth, g.worst_agreeing,
        (unsigned long long)(g.pixels - g.flipped), (unsigned long long)g.flipped,
        100.0 * double(g.flipped) / double(g.pixels), (unsigned long long)gpu.stats.rays,
        (unsigned long long)cpu.stats.rays, gpu.stats.render_ms, cpu.stats.render_ms);
    EXPECT_LE(g.worst_agreeing, kRelative);
    EXPECT_EQ(testing::count_non_finite(gpu.image), 0u);
    // The float image is the fp64 frame rounded to nearest, as the CPU reference's.
    for (size_t i = 0; i < gpu.fp64.size(); ++i)
      ASSERT_EQ(gpu.image.pixels[i].x, float(gpu.fp64[i].x)) << "pixel " << i;
    total.pixels += g.pixels;
    total.flipped += g.flipped;
    total.worst_agreeing = std::max(total.worst_agreeing, g.worst_agreeing);
  }
  std::printf(
      "[cuda-ref ] all: %llu pixels, largest relative difference %.3g where they agree, "
      "%llu (%.4f%%) beyond 1e-9\n",
      (unsigned long long)total.pixels, total.worst_agreeing, (unsigned long long)total.flipped,
      100.0 * double(total.flipped) / double(total.pixels));
  RecordProperty("worst_relative", std::to_string(total.worst_agreeing));
  RecordProperty("flipped_share", std::to_string(double(total.flipped) / double(total.pixels)));
  EXPECT_LE(double(total.flipped), kFlippedShare * double(total.pixels));
}

// The paper's workload at its size (1000 spheres, 1280 x 720, depth 5): the agreement on a frame
// of 921,600 pixels at 2 samples, and the speed the converged references get, at 16.
TEST(CudaReference, PaperWorkload) {
  RAYLAB_SKIP_WITHOUT_GPU();
  const Scene scene = generate_paper_scene(1000, 1);
  const RenderSettings s2 = small_settings(1280, 720, 2, 5);
  const Fp64Frame gpu = render_fp64("cuda-reference", scene, s2);
  const Fp64Frame cpu = render_fp64("reference", scene, s2);
  const Agreement g = compare(gpu.fp64, cpu.fp64);
  std::printf(
      "[cuda-ref ] paper workload 1280x720, 2 spp: largest relative difference %.3g in "
      "agreeing pixels; %llu of %llu beyond 1e-9 (%.4f%%); %.1f ms vs %.1f ms on the CPU\n",
      g.worst_agreeing, (unsigned long long)g.flipped, (unsigned long long)g.pixels,
      100.0 * double(g.flipped) / double(g.pixels), gpu.stats.render_ms, cpu.stats.render_ms);
  EXPECT_LE(g.worst_agreeing, kRelative);
  EXPECT_LE(double(g.flipped), kFlippedShare * double(g.pixels));

  const RenderSettings s16 = small_settings(1280, 720, 16, 5);
  const Fp64Frame fp64 = render_fp64("cuda-reference", scene, s16);
  RenderStats fp32_stats;
  const Image fp32 = testing::render_with("cuda-bvh", scene, s16, &fp32_stats);
  std::printf(
      "[cuda-ref ] paper workload 1280x720, 16 spp: cuda-reference %.1f ms (kernel %.1f "
      "ms, %.3g rays/s), cuda-bvh %.1f ms (kernel %.1f ms)\n",
      fp64.stats.render_ms, fp64.stats.kernel_ms,
      double(fp64.stats.rays) / (fp64.stats.kernel_ms * 1e-3), fp32_stats.render_ms,
      fp32_stats.kernel_ms);
  EXPECT_EQ(testing::count_non_finite(fp64.image), 0u);
  EXPECT_TRUE(testing::images_agree(fp32, fp64.image));
}

}  // namespace
}  // namespace raylab
