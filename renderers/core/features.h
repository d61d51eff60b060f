// Feature sets as compile-time parameters. A scene's features (scene_types.h, Scene::features())
// say what it uses; a kernel compiled for a subset of them leaves the rest out (tracer.h), and a
// renderer picks, at run time, the smallest compiled set that covers the scene.
#pragma once

#include <cstdint>

#include "hd.h"
#include "scene_types.h"

namespace raylab {

constexpr uint32_t kAllFeatures = ~0u;

RAYLAB_HD constexpr bool has_feature(uint32_t set, uint32_t feature) {
  return (set & feature) != 0;
}

// True when a kernel compiled for `compiled` can draw a scene that uses `used`.
RAYLAB_HD constexpr bool covers(uint32_t compiled, uint32_t used) {
  return (used & ~compiled) == 0;
}

// The feature sets the specialising variants (cuda-bvh, cpu-bvh) compile their tracer for,
// smallest first. Point and directional lights cost one branch and stay in every set.
constexpr uint32_t kLightsBasic = kFeaturePointLight | kFeatureDirectionalLight;
constexpr uint32_t kSpheresMirrors =
    kFeatureSpheres | kFeatureReflection | kLightsBasic | kFeatureAreaLight;  // paper benchmark
constexpr uint32_t kSpheresAll = kAllFeatures & ~kFeatureTriangles;
constexpr uint32_t kOpaqueAll = kAllFeatures & ~kFeatureRefraction;
constexpr uint32_t kSpecialisedFeatureSets[] = {kSpheresMirrors, kSpheresAll, kOpaqueAll,
                                                kAllFeatures};

// The smallest of kSpecialisedFeatureSets that covers a scene's `features`.
constexpr uint32_t specialised_feature_set(uint32_t features) {
  for (uint32_t set : kSpecialisedFeatureSets)
    if (covers(set, features)) return set;
  return kAllFeatures;
}

}  // namespace raylab
