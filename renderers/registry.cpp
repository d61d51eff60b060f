#include "renderers/registry.h"

#include <algorithm>

namespace raylab {

// One line per variant. Declared here rather than in a header: nothing else calls them.
void register_builtin_variants(Registry& registry);

Registry& Registry::instance() {
  static Registry registry = [] {
    Registry r;
    register_builtin_variants(r);
    return r;
  }();
  return registry;
}

void Registry::add(VariantInfo info) {
  variants_.push_back(std::move(info));
  std::sort(variants_.begin(), variants_.end(),
            [](const VariantInfo& a, const VariantInfo& b) { return a.name < b.name; });
}

const VariantInfo* Registry::find(const std::string& name) const {
  for (const VariantInfo& v : variants_)
    if (v.name == name) return &v;
  return nullptr;
}

const VariantInfo& Registry::get(const std::string& name) const {
  if (const VariantInfo* v = find(name)) return *v;
  std::string known;
  for (const VariantInfo& v : variants_) known += (known.empty() ? "" : ", ") + v.name;
  throw std::invalid_argument("unknown variant '" + name + "' (known: " + known + ")");
}

void check_supported(const VariantInfo& info, const Scene& scene, const RenderSettings& settings) {
  uint32_t missing = scene.features() & ~info.supported_features;
  if (missing)
    throw UnsupportedScene(info.name + " cannot render this scene: it does not support " +
                           describe_features(missing));
  if (settings.max_depth > info.max_depth)
    throw UnsupportedScene(info.name + " supports depth up to " + std::to_string(info.max_depth) +
                           ", asked for " + std::to_string(settings.max_depth));
}

}  // namespace raylab
