// The numerically hard cases of docs/model.md, each a scene in scenes/hard/: they must render
// without NaN, acne or leaks, and match the fp64 reference. Each test runs on every float CPU
// variant: cpu-baseline and cpu-omp (the shared tracer over brute force), cpu-bvh (over the wide
// BVHs, in packets), and cpu-embree and cpu-embree-packet where they are built (over Embree's
// own triangle test and traversal, one ray at a time and in packets, which must keep the same
// guarantees). The spawning cases (tests/support/hard_cases.h) run on the
// reference too: each says what must be true of the image (analytic_oracle.h), which the
// reference can fail as well as any variant.
#include <gtest/gtest.h>

#include <string>
#include <tuple>
#include <vector>

#include "tests/support/hard_cases.h"
#include "tests/support/render_helpers.h"

namespace raylab {
namespace {

using testing::count_non_finite;
using testing::hard_scene;
using testing::images_agree;
using testing::render_with;
using testing::scene_path;
using testing::small_settings;

Scene without_sphere(Scene scene, size_t index) {
  scene.spheres.erase(scene.spheres.begin() + long(index));
  scene.sphere_material.erase(scene.sphere_material.begin() + long(index));
  return scene;
}

float luminance(const Vec3f& c) {
  return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z;
}

// The float variants the hard cases hold for.
std::vector<std::string> variants_under_test() {
  std::vector<std::string> variants{"cpu-baseline", "cpu-omp", "cpu-bvh"};
#ifdef RAYLAB_HAVE_EMBREE
  variants.push_back("cpu-embree");
  variants.push_back("cpu-embree-packet");
#endif
  return variants;
}

std::string test_name(std::string name) {
  for (char& c : name)
    if (c == '-') c = '_';
  return name;
}

class HardCase : public ::testing::TestWithParam<std::tuple<std::string, const char*>> {};

TEST_P(HardCase, NoNanAndMatchesReference) {
  const auto& [variant, name] = GetParam();
  const Scene scene = hard_scene(name);
  const RenderSettings s = small_settings(160, 90, 1, 8);
  const Image reference = render_with("reference", scene, s);
  const Image image = render_with(variant, scene, s);
  EXPECT_EQ(count_non_finite(reference), 0u);
  EXPECT_EQ(count_non_finite(image), 0u);
  // Far from the origin the float inputs are coarse (a step of 1/128 at 65536) and the float
  // arithmetic on them is too; the reference computes on the same inputs in double.
  const bool far = std::string(name) == "far-from-origin" || std::string(name) == "coplanar-1e5";
  EXPECT_TRUE(far ? images_agree(image, reference, {.mean_abs = 5e-4, .differing_fraction = 0.01})
                  : images_agree(image, reference));
}

INSTANTIATE_TEST_SUITE_P(
    Scenes, HardCase,
    ::testing::Combine(::testing::ValuesIn(variants_under_test()),
                       ::testing::Values("glass-sphere", "total-internal-reflection",
                                         "occluder-behind-light", "camera-inside-sphere",
                                         "grazing-ground", "far-from-origin", "near-origin",
                                         "tiny-spheres", "shared-edges", "coplanar-1e3",
                                         "coplanar-1e4", "coplanar-1e5", "coincident-card",
                                         "back-to-back", "touching-spheres", "overlapping-spheres",
                                         "light-on-surface")),
    [](const auto& info) {
      return test_name(std::get<0>(info.param)) + "_" + test_name(std::get<1>(info.param));
    });

// The checks of one property each, per variant.
class HardCases : public ::testing::TestWithParam<std::string> {};

INSTANTIATE_TEST_SUITE_P(Variants, HardCases, ::testing::ValuesIn(variants_under_test()),
                         [](const auto& info) { return test_name(info.param); });

TEST_P(HardCases, OccluderBehindTheLightCastsNoShadow) {
  const Scene scene = hard_scene("occluder-behind-light");
  const RenderSettings s = small_settings(160, 90);
  // Sphere 2 is the occluder above the light, outside the view: with or without it, the image
  // must be the same to the bit.
  const ImageError e = compare_images(render_with(GetParam(), scene, s),
                                      render_with(GetParam(), without_sphere(scene, 2), s));
  EXPECT_EQ(e.max_abs, 0.0);
}

TEST_P(HardCases, CameraInsideASphereSeesItsInside) {
  const Image image =
      render_with(GetParam(), hard_scene("camera-inside-sphere"), small_settings(80, 45));
  for (size_t i = 0; i < image.pixels.size(); ++i)
    ASSERT_GT(luminance(image.pixels[i]), 0.0f) << "pixel " << i << " shows the background";
}

TEST_P(HardCases, GrazingGroundHasNoAcne) {
  // Without its one sphere the ground has nothing to be shadowed by: every ground pixel must
  // be lit (ambient alone is 0.02; lit is above 0.3).
  const Scene scene = without_sphere(hard_scene("grazing-ground"), 1);
  const Image image = render_with(GetParam(), scene, small_settings(320, 180));
  uint64_t ground = 0, dark = 0;
  for (const Vec3f& p : image.pixels) {
    if (luminance(p) == 0.0f) continue;  // sky
    ++ground;
    if (luminance(p) < 0.1f) ++dark;
  }
  EXPECT_GT(ground, image.pixels.size() / 3);
  EXPECT_EQ(dark, 0u) << dark << " of " << ground << " ground pixels are in shadow (acne)";
}

TEST_P(HardCases, FarFromOriginLooksLikeNearOrigin) {
  const RenderSettings s = small_settings(160, 90);
  const Image far = render_with(GetParam(), hard_scene("far-from-origin"), s);
  const Image near = render_with(GetParam(), hard_scene("near-origin"), s);
  // At 65536 a float steps by 1/128, so silhouettes may move by a pixel; shading may not.
  EXPECT_TRUE(images_agree(far, near, {.mean_abs = 5e-3, .differing_fraction = 0.03}));
}

TEST_P(HardCases, SharedTriangleEdgesDoNotLeak) {
  const Image image = render_with(GetParam(), hard_scene("shared-edges"), small_settings(400, 225));
  auto is_background = [](const Vec3f& p) { return p.x == 1.0f && p.y == 0.0f && p.z == 0.0f; };
  uint64_t leaks = 0;
  for (uint32_t y = 0; y < image.height; ++y) {
    int first = -1, last = -1;
    for (uint32_t x = 0; x < image.width; ++x)
      if (!is_background(image.at(x, y))) {
        if (first < 0) first = int(x);
        last = int(x);
      }
    for (int x = first + 1; x < last; ++x)
      if (is_background(image.at(uint32_t(x), y))) ++leaks;
  }
  EXPECT_EQ(leaks, 0u) << "camera rays slipped between triangles";
}

TEST_P(HardCases, TinySpheresAreLitNotSelfShadowed) {
  const Scene scene = hard_scene("tiny-spheres");
  const Image image = render_with(GetParam(), scene, small_settings(160, 90));
  // The light sits at the camera: every visible point of a tiny sphere faces it, so it must be
  // brighter than ambient alone (0.2 * 0.8 * 0.2 = 0.032 in red).
  uint64_t sphere_pixels = 0, unlit = 0;
  for (const Vec3f& p : image.pixels) {
    if (p.x <= p.y * 1.5f) continue;  // the grey backdrop
    ++sphere_pixels;
    if (p.x < 0.05f) ++unlit;
  }
  EXPECT_GT(sphere_pixels, 100u);
  EXPECT_EQ(unlit, 0u) << unlit << " of " << sphere_pixels << " in self-shadow";
}

// Every CPU variant, the reference included, on every spawning case: the image is what the
// geometry says (tests/support/hard_cases.h lists each case's criterion).
class SpawningCase
    : public ::testing::TestWithParam<std::tuple<std::string, testing::SpawningCase>> {};

std::vector<std::string> every_cpu_variant() {
  std::vector<std::string> v = variants_under_test();
  v.insert(v.begin(), "reference");
  return v;
}

TEST_P(SpawningCase, ImageIsWhatTheGeometrySays) {
  const auto& [variant, c] = GetParam();
  testing::expect_spawning_case(variant, c);
}

INSTANTIATE_TEST_SUITE_P(Scenes, SpawningCase,
                         ::testing::Combine(::testing::ValuesIn(every_cpu_variant()),
                                            ::testing::ValuesIn(testing::kSpawningCases)),
                         [](const auto& info) {
                           return test_name(std::get<0>(info.param)) + "_" +
                                  test_name(std::get<1>(info.param).name);
                         });

// The oracle check can fail: the oracle's own image passes it, and the same image with one
// decided surface pixel lost its light, or made NaN, does not.
TEST(SpawningOracle, CatchesALostLightAndANan) {
  const testing::OracleImage& oracle = testing::hard_case_oracle("coplanar-1e5", 160, 90);
  Image image(160, 90);
  size_t some_surface = 0;
  for (size_t i = 0; i < image.pixels.size(); ++i) {
    const Vec3d e = oracle.pixels[i].expected;
    image.pixels[i] = Vec3f(float(e.x), float(e.y), float(e.z));
    if (oracle.pixels[i].robust && e.x > 0.1) some_surface = i;
  }
  ASSERT_GT(some_surface, 0u);
  EXPECT_TRUE(testing::matches_oracle(image, oracle));
  Image dark = image;
  dark.pixels[some_surface].x = 0.08f;  // ambient only: the red light shadowed
  EXPECT_FALSE(testing::matches_oracle(dark, oracle));
  Image nan = image;
  nan.pixels[3].y = NAN;
  EXPECT_FALSE(testing::matches_oracle(nan, oracle));
}

// At its own odd resolution the centre pixel's ray meets the floor exactly where a point light
// lies on it: the pixel is finite and, like the floor around it, gets nothing from that light.
class ZeroDistanceLight : public ::testing::TestWithParam<std::string> {};

INSTANTIATE_TEST_SUITE_P(Variants, ZeroDistanceLight, ::testing::ValuesIn(every_cpu_variant()),
                         [](const auto& info) { return test_name(info.param); });

TEST_P(ZeroDistanceLight, LightOnTheSurfaceAtTheCentrePixel) {
  const Scene scene = hard_scene("light-on-surface");
  const uint32_t w = scene.camera.width, h = scene.camera.height;
  ASSERT_EQ(w % 2, 1u);
  ASSERT_EQ(h % 2, 1u);
  const Image image = render_with(GetParam(), scene, small_settings(w, h, 1, 1));
  const testing::OracleImage& oracle = testing::hard_case_oracle("light-on-surface", w, h);
  const size_t centre = size_t(h / 2) * w + w / 2;
  EXPECT_TRUE(oracle.pixels[centre].robust);
  EXPECT_EQ(count_non_finite(image), 0u);
  EXPECT_TRUE(testing::matches_oracle(image, oracle));
}

}  // namespace
}  // namespace raylab
