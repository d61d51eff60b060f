#include "experiments/sweep.h"

#include <fnmatch.h>

#include <set>

#include "renderers/gcc_restrict_false_positive.h"

namespace raylab {

using nlohmann::json;

json Point::params(const ExperimentSpec& spec) const {
  json p = {{"scene", spec.scenes.at(scene_index).name},
            {"variant", variant},
            {"width", settings.width},
            {"height", settings.height},
            {"spp", settings.spp},
            {"depth", settings.max_depth},
            {"seed", settings.seed}};
  if (spheres) p["spheres"] = *spheres;
  if (threads_is_axis) p["threads"] = settings.threads;
  return p;
}

std::string Point::label(const ExperimentSpec& spec) const {
  std::string text = variant + " " + spec.scenes.at(scene_index).name;
  if (spheres) text += " spheres=" + std::to_string(*spheres);
  RAYLAB_IGNORE_GCC_RESTRICT_BEGIN  // "x" + std::string: GCC 12's false -Wrestrict
  text += " " + std::to_string(settings.width) + "x" + std::to_string(settings.height) +
          " spp=" + std::to_string(settings.spp) + " depth=" + std::to_string(settings.max_depth) +
          " seed=" + std::to_string(settings.seed);
  RAYLAB_IGNORE_GCC_RESTRICT_END
  if (threads_is_axis) text += " threads=" + std::to_string(settings.threads);
  return text;
}

static std::string make_id(const Point& p, const ExperimentSpec& spec) {
  std::string id = "scene=" + spec.scenes.at(p.scene_index).name;
  if (p.spheres) id += ";spheres=" + std::to_string(*p.spheres);
  id += ";variant=" + p.variant + ";width=" + std::to_string(p.settings.width) +
        ";height=" + std::to_string(p.settings.height) + ";spp=" + std::to_string(p.settings.spp) +
        ";depth=" + std::to_string(p.settings.max_depth) +
        ";seed=" + std::to_string(p.settings.seed);
  if (p.threads_is_axis) id += ";threads=" + std::to_string(p.settings.threads);
  return id;
}

static bool value_matches(const json& want, const json& have) {
  if (want.is_string()) {
    if (!have.is_string()) return false;
    return fnmatch(want.get<std::string>().c_str(), have.get<std::string>().c_str(), 0) == 0;
  }
  if (want.is_number() && have.is_number()) return want.get<double>() == have.get<double>();
  return false;
}

bool filter_matches(const json& filter, const json& params) {
  for (const auto& [key, want] : filter.items()) {
    auto it = params.find(key);
    if (it == params.end()) return false;
    const json& have = *it;
    if (want.is_array()) {
      bool any = false;
      for (const json& w : want) any = any || value_matches(w, have);
      if (!any) return false;
    } else if (want.is_object()) {
      if (!have.is_number()) return false;
      double v = have.get<double>();
      if (want.contains("min") && v < want["min"].get<double>()) return false;
      if (want.contains("max") && v > want["max"].get<double>()) return false;
    } else if (!value_matches(want, have)) {
      return false;
    }
  }
  return true;
}

bool id_matches_pattern(const std::string& id, const std::string& pattern) {
  // Whole parameters only: "spheres=10" must not pick spheres=100.
  std::string glob = "*;" + pattern + ";*";
  std::string text = ";" + id + ";";
  return fnmatch(glob.c_str(), text.c_str(), 0) == 0;
}

std::vector<Point> expand_sweep(const ExperimentSpec& spec) {
  std::vector<Point> points;
  std::set<std::string> ids;
  const SweepAxes& a = spec.axes;
  std::vector<int> threads = a.threads.empty() ? std::vector<int>{0} : a.threads;
  for (size_t s = 0; s < spec.scenes.size(); ++s) {
    const SceneSpec& scene = spec.scenes[s];
    std::vector<std::optional<uint32_t>> sphere_counts;
    if (scene.generated()) {
      for (uint32_t n : scene.spheres.empty() ? a.spheres : scene.spheres)
        sphere_counts.push_back(n);
    } else {
      sphere_counts.push_back(std::nullopt);
    }
    for (const auto& spheres : sphere_counts)
      for (const std::string& variant : a.variants)
        for (const Resolution& res : a.resolutions)
          for (uint32_t spp : a.spp)
            for (uint32_t depth : a.depth)
              for (uint64_t seed : a.seeds)
                for (int t : threads) {
                  Point p;
                  p.scene_index = s;
                  p.spheres = spheres;
                  p.variant = variant;
                  p.settings.width = res.width;
                  p.settings.height = res.height;
                  p.settings.spp = spp;
                  p.settings.max_depth = depth;
                  p.settings.seed = seed;
                  p.settings.threads = t;
                  p.threads_is_axis = !a.threads.empty();
                  json params = p.params(spec);
                  bool excluded = false;
                  for (const json& f : spec.exclude)
                    excluded = excluded || filter_matches(f, params);
                  if (excluded) continue;
                  if (!spec.only.empty()) {
                    bool kept = false;
                    for (const json& f : spec.only) kept = kept || filter_matches(f, params);
                    if (!kept) continue;
                  }
                  p.id = make_id(p, spec);
                  if (!ids.insert(p.id).second)
                    throw SpecError((spec.path.empty() ? "spec" : spec.path) +
                                    ": axes: two points have the id " + p.id);
                  points.push_back(std::move(p));
                }
  }
  return points;
}

}  // namespace raylab
