// Reference images to measure a point's error against, rendered once and cached: in memory
// while the scene is current, and on disk (PFM, lossless) in a folder beside the results, so a
// resumed run does not render them again. The workers of a multi-GPU run share that folder:
// a flock on FOLDER/.lock lets one process at a time render a missing reference, so the others
// read its file instead of rendering it again.
//   same seed: the reference variant at the point's own settings and seed, so the difference
//              is arithmetic error alone (same random numbers);
//   converged: the reference variant at a high spp and a seed of its own (total error, noise
//              included: what a speed-against-error plot wants).
#pragma once

#include <map>
#include <string>

#include "experiments/spec.h"
#include "renderers/core/image.h"
#include "renderers/renderer.h"
#include "renderers/scene/scene.h"

namespace raylab {

struct ReferenceImage {
  const Image* image = nullptr;  // null when it could not be rendered
  std::string error;             // why not
  bool rendered_now = false;     // false: from the cache
  double render_ms = 0;
};

class ReferenceCache {
 public:
  // `folder` is created on first use.
  ReferenceCache(std::string folder, ReferenceSpec spec);

  // `scene_key` names the scene and its generator parameters ("scene=x;spheres=10").
  ReferenceImage same_seed(const std::string& scene_key, const Scene& scene,
                           const RenderSettings& settings);
  ReferenceImage converged(const std::string& scene_key, const Scene& scene,
                           const RenderSettings& settings);
  // Drops the images held in memory (the disk cache stays): call when the scene changes.
  void forget_in_memory();

  // The settings a reference is rendered with, for cost estimates.
  static RenderSettings same_seed_settings(const RenderSettings& point);
  RenderSettings converged_settings(const RenderSettings& point) const;
  std::string key(const std::string& variant, const std::string& scene_key,
                  const RenderSettings& s) const;
  const std::string& same_seed_variant() const { return spec_.variant; }
  const std::string& converged_variant() const;

 private:
  ReferenceImage get(const std::string& variant, const std::string& scene_key, const Scene& scene,
                     const RenderSettings& settings);
  std::string folder_;
  ReferenceSpec spec_;
  std::map<std::string, Image> images_;
  std::map<std::string, std::string> failures_;
};

// Characters safe in a file name: letters, digits, '-', '_', '.'; others become '_'.
std::string file_name_from_id(const std::string& id);

}  // namespace raylab
