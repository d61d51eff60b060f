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

}  // namespace raylab
