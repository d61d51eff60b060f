// Checks on a built Scene, whoever built it (a loader, the generator, code in a test): the
// invariants every renderer relies on. The JSON loader reports the same problems earlier and with
// JSON paths; this is the net under scenes made in code.
#pragma once

#include <string>
#include <vector>

#include "renderers/scene/scene.h"

namespace raylab {

// Limits the format and the renderers agree on (scenes/README.md).
inline constexpr uint32_t kMaxImageSide = 32768;
inline constexpr uint32_t kMaxAreaLightSamples = 64;  // n, for n x n

// True when a triangle has (numerically) no area: its normal would be undefined. Relative to the
// longest edge, so it means the same at every scale.
bool triangle_is_degenerate(Vec3f a, Vec3f b, Vec3f c);

// Every problem found, one message each, naming the array and index ("spheres[3]: ...").
// Empty means valid.
std::vector<std::string> validate_scene(const Scene& scene);

}  // namespace raylab
