// The paper's random-sphere benchmark scene, for any sphere count: experiments sweep the count
// without a file per point. `raylab scene generate` writes the same scene to a file, and
// scenes/paper-benchmark.json is its output for 1000 spheres, seed 1.
#pragma once

#include <cstdint>

#include "renderers/scene/scene.h"

namespace raylab {

// The ground sphere (index 0, material 0), then `sphere_count` random spheres (sphere i + 1 has
// material i + 1): centre x in [-11, 11), y in [-3, 7), z in [5, 20), radius in (0, 1), diffuse
// colour uniform in [0, 1) per channel, reflectivity 1 for every fifth sphere (i % 5 == 0). The
// camera, the two area lights, ambient and background are the paper's (docs/paper-scenes.md).
//
// Deterministic on every platform: the numbers come from Philox4x32-10 (renderers/core/rng.h)
// keyed by the seed and counted by the sphere index, turned into floats by exact integer
// arithmetic, so no library distribution and no rounding mode can change them.
Scene generate_paper_scene(uint32_t sphere_count, uint64_t seed);

}  // namespace raylab
