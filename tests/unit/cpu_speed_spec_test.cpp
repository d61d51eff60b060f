// experiments/specs/cpu-speed.json (docs/fast-variants.md, "cpu-bvh in packets"): it parses, names
// variants every build knows, and sweeps the paper workload and glossy-glass on cpu-bvh,
// cpu-embree and cpu-embree-packet at the paper's 1280x720, 5 spp, depth 5.
#include <gtest/gtest.h>

#include <set>
#include <string>

#include "experiments/spec.h"
#include "experiments/sweep.h"
#include "renderers/scene/scene_json.h"

namespace raylab {
namespace {

TEST(CpuSpeedSpec, SweepsBothScenesOnTheThreeVariants) {
  const std::string path = std::string(RAYLAB_SOURCE_DIR) + "/experiments/specs/cpu-speed.json";
  ExperimentSpec spec;
  ASSERT_NO_THROW(spec = load_spec_file(path));
  EXPECT_NO_THROW(check_variant_names(spec));
  EXPECT_EQ(spec.name, "cpu-speed");
  const auto points = expand_sweep(spec);
  ASSERT_EQ(points.size(), 6u);
  std::set<std::string> variants;
  for (const auto& p : points) {
    variants.insert(p.variant);
    EXPECT_EQ(p.settings.width, 1280u);
    EXPECT_EQ(p.settings.height, 720u);
    EXPECT_EQ(p.settings.spp, 5u);
    EXPECT_EQ(p.settings.max_depth, 5u);
  }
  EXPECT_EQ(variants, (std::set<std::string>{"cpu-bvh", "cpu-embree", "cpu-embree-packet"}));
  // The incoherent scene it names loads, with glossy reflection and refraction.
  const Scene glossy =
      load_scene_file(std::string(RAYLAB_SOURCE_DIR) + "/scenes/glossy-glass.json");
  EXPECT_TRUE(glossy.features() & kFeatureGlossy);
  EXPECT_TRUE(glossy.features() & kFeatureRefraction);
  EXPECT_EQ(glossy.spheres.size(), 1001u);
}

}  // namespace
}  // namespace raylab
