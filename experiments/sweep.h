// Sweep expansion: the spec's scenes and axes as a cartesian product, filtered by the spec's
// exclude/only lists and by --only patterns, in an order that keeps each scene's points
// together (a scene is built once for all of them).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "experiments/spec.h"
#include "renderers/renderer.h"

namespace raylab {

struct Point {
  // "scene=paper-random;spheres=1000;variant=cuda-fixed;width=1280;height=720;spp=5;depth=5;
  // seed=1" (threads last, only when it is an axis): stable across runs, what --resume matches.
  std::string id;
  size_t scene_index = 0;           // into ExperimentSpec::scenes
  std::optional<uint32_t> spheres;  // generated scenes only
  std::string variant;
  RenderSettings settings;
  bool threads_is_axis = false;

  // The parameters as a record stores them (params in docs/results-schema.md).
  nlohmann::json params(const ExperimentSpec& spec) const;
  // "cpu-omp spheres=1000 1280x720 spp=5 depth=5 seed=1": for progress lines and NVTX.
  std::string label(const ExperimentSpec& spec) const;
};

// Throws SpecError when two points would have the same id.
std::vector<Point> expand_sweep(const ExperimentSpec& spec);

// True when every key of `filter` matches `params`: a value (strings may use * and ?
// wildcards), any of a list of values, or a {"min", "max"} range (inclusive). A key the
// point has no value for (spheres of a scene file) does not match.
bool filter_matches(const nlohmann::json& filter, const nlohmann::json& params);

// --only: a glob over whole parameters of the point id: "variant=cpu-omp" picks every cpu-omp
// point, "spheres=10" picks spheres=10 but not spheres=100, "variant=cuda-*" every CUDA
// variant, and "spheres=10;*spp=4" narrows further.
bool id_matches_pattern(const std::string& id, const std::string& pattern);

}  // namespace raylab
