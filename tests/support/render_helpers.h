// Rendering helpers for tests: one call from a variant name and a scene to an image.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "renderers/core/image_compare.h"
#include "renderers/registry.h"
#include "renderers/scene/scene_json.h"

namespace raylab::testing {

inline std::string scene_path(const std::string& relative) {
  return std::string(RAYLAB_SOURCE_DIR) + "/scenes/" + relative;
}

inline RenderSettings small_settings(uint32_t width, uint32_t height, uint32_t spp = 1,
                                     uint32_t depth = 5, uint64_t seed = 7) {
  RenderSettings s;
  s.width = width;
  s.height = height;
  s.spp = spp;
  s.max_depth = depth;
  s.seed = seed;
  return s;
}

inline Image render_with(const std::string& variant, const Scene& scene,
                         const RenderSettings& settings, RenderStats* stats = nullptr) {
  const VariantInfo& info = Registry::instance().get(variant);
  check_supported(info, scene, settings);
  auto renderer = info.create();
  renderer->prepare(scene, settings);
  Image image;
  RenderStats s = renderer->render(image);
  if (stats) *stats = s;
  return image;
}

// Pixels whose colour is not bit-identical between two images of the same size.
inline uint64_t bit_differences(const Image& a, const Image& b) {
  uint64_t n = 0;
  for (size_t i = 0; i < a.pixels.size(); ++i)
    if (a.pixels[i].x != b.pixels[i].x || a.pixels[i].y != b.pixels[i].y ||
        a.pixels[i].z != b.pixels[i].z)
      ++n;
  return n;
}

inline uint64_t count_non_finite(const Image& image) {
  uint64_t n = 0;
  for (const Vec3f& p : image.pixels)
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) ++n;
  return n;
}

// The agreement every float variant must reach against another float variant or the fp64
// reference (docs/model.md, "Agreement between variants"): float rounding moves a pixel by far
// less than one 8-bit step, and the rare pixels where it flips a discrete decision (a shadow
// ray grazing an occluder's silhouette, a glossy ray that crosses the surface) stay rare.
struct Tolerance {
  double mean_abs = 5e-5;
  double differing_fraction = 3e-3;  // pixels off by more than 1/255 in any channel
};

inline ::testing::AssertionResult images_agree(const Image& test, const Image& reference,
                                               Tolerance tol = {}) {
  const ImageError e = compare_images(test, reference);
  if (e.nan_or_inf == 0 && e.mean_abs <= tol.mean_abs &&
      e.differing_fraction <= tol.differing_fraction)
    return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << "mean abs " << e.mean_abs << " (limit " << tol.mean_abs << "), differing pixels "
         << e.differing_fraction * 100 << "% (limit " << tol.differing_fraction * 100
         << "%), max abs " << e.max_abs << ", rmse " << e.rmse << ", NaN/Inf " << e.nan_or_inf;
}

// `variant` against the fp64 reference, within the tolerance every fp32 variant meets; the
// error, `sibling`'s (the variant it is a form of), and the pixels where the two are not
// bit-identical, in the log. `as_close_as_sibling`: for a scene where the fp32 tracer itself is
// farther from the reference than that tolerance, `variant` must be as close as `sibling` is,
// with the tolerance on top.
inline void expect_matches_reference(const std::string& variant, const std::string& sibling,
                                     const std::string& label, const Scene& scene,
                                     const RenderSettings& s, bool as_close_as_sibling = false) {
  const Image reference = render_with("reference", scene, s);
  const Image image = render_with(variant, scene, s);
  const Image other = render_with(sibling, scene, s);
  ASSERT_EQ(image.pixels.size(), reference.pixels.size());
  EXPECT_EQ(count_non_finite(image), 0u) << label;
  const ImageError e = compare_images(image, reference);
  const ImageError es = compare_images(other, reference);
  std::printf(
      "[%s] %s: against reference mean abs %.3g, %.3f%% of pixels off by > 1/255 "
      "(%s %.3g, %.3f%%); %llu of %zu pixels not bit-identical to %s\n",
      variant.c_str(), label.c_str(), e.mean_abs, e.differing_fraction * 100, sibling.c_str(),
      es.mean_abs, es.differing_fraction * 100, (unsigned long long)bit_differences(image, other),
      image.pixels.size(), sibling.c_str());
  if (!as_close_as_sibling) {
    EXPECT_TRUE(images_agree(image, reference)) << label;
    return;
  }
  const Tolerance tol;
  EXPECT_LE(e.mean_abs, es.mean_abs * 1.25 + tol.mean_abs) << label;
  EXPECT_LE(e.differing_fraction, es.differing_fraction * 1.25 + tol.differing_fraction) << label;
}

}  // namespace raylab::testing
