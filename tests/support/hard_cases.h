// The spawning hard cases of scenes/hard/ (scripts/make-hard-scenes.py writes them) and what
// each must show, for the CPU tests (tests/cpu/hard_cases_test.cpp) and the GPU ones
// (tests/gpu/cuda_variants_test.cpp) alike: every pixel the analytic oracle decides
// (analytic_oracle.h) has the oracle's colour. So that a test cannot pass by deciding nothing,
// each case also says how much the oracle must decide: a share of the pixels, and how many
// light samples must reach a decided point and how many must be blocked on their way.
#pragma once

#include <cstdio>
#include <map>
#include <mutex>
#include <ostream>
#include <string>
#include <string_view>

#include "renderers/scene/scene_json.h"
#include "tests/support/analytic_oracle.h"
#include "tests/support/render_helpers.h"

namespace raylab::testing {

struct SpawningCase {
  const char* name;       // scenes/hard/NAME.json
  const char* criterion;  // what must be true of the image, in words
  double min_decided;     // share of the pixels the oracle must decide
  uint64_t min_lit;       // light samples reaching decided points, at least
  uint64_t min_shadowed;  // light samples blocked before decided points, at least
};

// The thresholds are about 80% of what the oracle decides at 160 x 90 (printed by each test).
inline const SpawningCase kSpawningCases[] = {
    {"coplanar-1e3", "every floor pixel shows both lights: nothing can shadow a flat floor", 0.9,
     9000, 0},
    {"coplanar-1e4", "every floor pixel shows both lights: nothing can shadow a flat floor", 0.9,
     9000, 0},
    {"coplanar-1e5", "every floor pixel shows both lights: nothing can shadow a flat floor", 0.85,
     8500, 0},
    {"coincident-card",
     "the cards show the front lights everywhere and the back light nowhere (no speckle from "
     "the coincident twin, no light through it)",
     0.85, 13000, 1500},
    {"back-to-back",
     "faces with a twin behind them are lit as the geometry says; contact shadows at the foot "
     "of each box",
     0.85, 12000, 650},
    {"touching-spheres",
     "lit where the light reaches, unlit in the contact shadows of touching spheres and of "
     "spheres resting on the floor",
     0.85, 14500, 500},
    {"overlapping-spheres",
     "lit and unlit as the geometry says around overlapping, sunk, cut and coincident spheres",
     0.85, 13000, 850},
    {"light-on-surface",
     "lights on the surface they would light give it nothing and every pixel is finite", 0.5, 7500,
     7500},
};

inline void PrintTo(const SpawningCase& c, std::ostream* os) {
  *os << c.name;
}

inline Scene hard_scene(const std::string& name) {
  return load_scene_file(scene_path("hard/" + name + ".json"));
}

// The oracle's image of a hard case, worked out once per scene and size. The name is taken by
// value (a string_view): a reference parameter bound to a temporary made GCC 13 warn that the
// returned reference (into the cache) might dangle (-Wdangling-reference, a false positive).
inline const OracleImage& hard_case_oracle(std::string_view name_view, uint32_t width,
                                           uint32_t height) {
  const std::string name(name_view);
  static std::mutex mutex;
  static std::map<std::string, OracleImage> cache;
  const std::string key = name + "@" + std::to_string(width) + "x" + std::to_string(height);
  std::lock_guard<std::mutex> lock(mutex);
  auto it = cache.find(key);
  if (it == cache.end())
    it = cache.emplace(key, direct_lighting_oracle(hard_scene(name), width, height)).first;
  return it->second;
}

// The case's image from `variant` at 160 x 90 (depth 3: the materials are diffuse, so depth
// changes nothing but must not break anything) against its oracle.
inline void expect_spawning_case(const std::string& variant, const SpawningCase& c,
                                 uint32_t width = 160, uint32_t height = 90) {
  const Scene scene = hard_scene(c.name);
  const Image image = render_with(variant, scene, small_settings(width, height, 1, 3));
  const OracleImage& oracle = hard_case_oracle(c.name, width, height);
  std::printf(
      "[ oracle   ] %s: %llu of %u pixels decided (%llu on surfaces), %llu light samples "
      "lit, %llu shadowed\n",
      c.name, (unsigned long long)oracle.robust, width * height,
      (unsigned long long)oracle.on_surface, (unsigned long long)oracle.lit,
      (unsigned long long)oracle.shadowed);
  EXPECT_EQ(count_non_finite(image), 0u) << variant << " on " << c.name;
  EXPECT_GE(double(oracle.robust), c.min_decided * double(width) * height) << c.name;
  EXPECT_GE(oracle.lit, c.min_lit) << c.name;
  EXPECT_GE(oracle.shadowed, c.min_shadowed) << c.name;
  EXPECT_TRUE(matches_oracle(image, oracle)) << variant << " on " << c.name << ": " << c.criterion;
}

}  // namespace raylab::testing
