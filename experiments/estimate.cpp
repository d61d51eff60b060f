#include "experiments/estimate.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <thread>

#include "experiments/references.h"
#include "renderers/registry.h"

namespace raylab {

namespace {

// Ray-object intersection tests per second, from measurements of the paper's workload
// (experiments/README.md); only the order of magnitude matters.
double tests_per_second(const std::string& variant) {
  const VariantInfo* info = Registry::instance().find(variant);
  bool cuda = info ? info->device == Device::Cuda : variant.rfind("cuda", 0) == 0;
  if (cuda) return 2e11;
  double single = 1e8;
  if (variant == "reference") single = 6e7;  // double precision
  // Every CPU variant but the paper's serial baseline runs OpenMP over pixels.
  bool parallel = variant != "cpu-baseline";
  unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  return parallel ? single * cores : single;
}

// Variants over a BVH (ours, Embree, the reference) test O(log n) objects per ray, not n.
bool has_acceleration_structure(const std::string& variant) {
  return variant == "reference" || variant.find("bvh") != std::string::npos ||
         variant.find("embree") != std::string::npos;
}

// Objects tested per ray. For a BVH, about 4 log2(n) + 8 box and primitive tests: on the
// paper's 1001 spheres that is 48, and cpu-bvh measured 46 a ray on this rate model
// (reports/baselines/cpu-table2-xeon-2core.md: 30.4 M rays in 7.0 s on 2 cores).
double objects_per_ray(const std::string& variant, double objects) {
  if (!has_acceleration_structure(variant)) return objects;
  return std::min(objects, 4 * std::log2(objects + 1) + 8);
}

}  // namespace

double estimate_frame_seconds(const ExperimentSpec& spec, const Point& point,
                              const std::string& variant, const RenderSettings& s) {
  const SceneSpec& scene = spec.scenes.at(point.scene_index);
  double objects = scene.generated() ? double(point.spheres.value_or(0)) + 1 : 12;
  // Per sample: the camera ray, 8 shadow rays (2 lights x 2x2 samples) per hit, and a fifth
  // of the hits reflecting further.
  double bounces = 1 + 0.25 * (std::min<double>(s.max_depth, 8) - 1);
  double rays = double(s.width) * s.height * s.spp * 9 * bounces;
  return rays * objects_per_ray(variant, objects) / tests_per_second(variant) + 1e-4;
}

std::vector<double> estimate_plan_seconds(const ExperimentSpec& spec,
                                          const std::vector<Point>& points) {
  std::vector<double> out;
  std::set<std::string> references_seen;
  ReferenceCache keys("", spec.references);
  const StoppingRule& rule = spec.repetitions;
  for (const Point& p : points) {
    double frame = estimate_frame_seconds(spec, p, p.variant, p.settings);
    double runs = std::max<double>(rule.min_runs, std::ceil(rule.min_time_s / frame));
    runs = std::min<double>(runs, rule.max_runs);
    double seconds = std::min(frame * (rule.warmup_runs + runs), rule.max_time_s + frame);
    if (!spec.metrics.empty()) seconds += frame * 2;
    std::string scene_key = "scene=" + spec.scenes[p.scene_index].name +
                            (p.spheres ? ";spheres=" + std::to_string(*p.spheres) : "");
    auto add_reference = [&](const std::string& variant, const RenderSettings& s) {
      if (references_seen.insert(keys.key(variant, scene_key, s)).second)
        seconds += estimate_frame_seconds(spec, p, variant, s);
    };
    if (spec.references.same_seed)
      add_reference(keys.same_seed_variant(), ReferenceCache::same_seed_settings(p.settings));
    if (spec.references.converged)
      add_reference(keys.converged_variant(), keys.converged_settings(p.settings));
    out.push_back(seconds);
  }
  return out;
}

}  // namespace raylab
