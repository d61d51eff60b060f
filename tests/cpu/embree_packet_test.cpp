// cpu-embree-packet (renderers/cpu/embree_accel.h, EmbreePacketAccel): the same tracer over the
// same Embree scene, its camera and shadow rays through rtcIntersect8 / rtcOccluded8. Its
// callbacks must give each lane of a packet the rules they give a single ray, so its image is
// within the float tolerance of `reference`'s, as cpu-embree's, with the same rays; the hard
// cases are in hard_cases_test.cpp.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "renderers/registry.h"
#include "tests/support/render_helpers.h"

#ifdef RAYLAB_HAVE_EMBREE
#include "renderers/cpu/cpu_renderer.h"
#include "renderers/cpu/embree_accel.h"
#endif

namespace raylab {
namespace {

#ifdef RAYLAB_HAVE_EMBREE

using testing::bit_differences;
using testing::count_non_finite;
using testing::images_agree;
using testing::render_with;
using testing::scene_path;
using testing::small_settings;

// Against the fp64 reference as every fp32 variant is (testing::expect_matches_reference), or,
// where the fp32 tracer itself is not that close, as close as cpu-embree is.
void expect_matches_reference(const std::string& label, const Scene& scene, const RenderSettings& s,
                              bool as_close_as_cpu_embree = false) {
  testing::expect_matches_reference("cpu-embree-packet", "cpu-embree", label, scene, s,
                                    as_close_as_cpu_embree);
}

TEST(CpuEmbreePacket, IsRegisteredAndDescribed) {
  const VariantInfo* info = Registry::instance().find("cpu-embree-packet");
  ASSERT_NE(info, nullptr);
  EXPECT_EQ(info->precision, "fp32");
  EXPECT_EQ(info->device, Device::Cpu);
  EXPECT_NE(info->description.find("rtcOccluded8"), std::string::npos) << info->description;
}

TEST(CpuEmbreePacket, Figure1MatchesReference) {
  expect_matches_reference("paper-figure1", load_scene_file(scene_path("paper-figure1.json")),
                           small_settings(128, 72, 2, 3));
}

TEST(CpuEmbreePacket, BenchmarkSceneMatchesReference) {
  expect_matches_reference("paper-benchmark", load_scene_file(scene_path("paper-benchmark.json")),
                           small_settings(64, 36, 2, 5));
}

// obj-tetra: every fp32 variant speckles under its glass cube (embree_variants_test.cpp).
TEST(CpuEmbreePacket, ObjTetraMatchesReference) {
  expect_matches_reference("obj-tetra", load_scene_file(scene_path("obj-tetra.json")),
                           small_settings(96, 54, 1, 5), true);
}

// The same rays as cpu-embree (and so as every variant): the packets only group them.
TEST(CpuEmbreePacket, ShootsTheSameRaysAsCpuEmbree) {
  const Scene scene = load_scene_file(scene_path("paper-benchmark.json"));
  const RenderSettings s = small_settings(61, 33, 2, 5);  // partial tiles at both edges
  CpuRenderer<Fp32, CpuThreading::OpenMP, EmbreeAccel> single("cpu-embree");
  CpuRenderer<Fp32, CpuThreading::OpenMP, EmbreePacketAccel> packet("cpu-embree-packet");
  single.prepare(scene, s);
  packet.prepare(scene, s);
  Image a, b;
  const RenderStats ss = single.render(a);
  const RenderStats sp = packet.render(b);
  EXPECT_EQ(sp.rays, ss.rays);
  EXPECT_TRUE(images_agree(b, a));
}

#else

TEST(CpuEmbreePacket, NotBuilt) {
  EXPECT_EQ(Registry::instance().find("cpu-embree-packet"), nullptr);
  GTEST_SKIP() << "built without Embree (libembree-dev): no cpu-embree-packet";
}

#endif

}  // namespace
}  // namespace raylab
