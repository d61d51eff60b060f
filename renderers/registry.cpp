#include "renderers/registry.h"

#include <algorithm>

#include "renderers/edit_distance.h"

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

const std::vector<KnownVariant>& known_variants() {
  static const std::vector<KnownVariant> list = {
      {"reference", Device::Cpu},       {"cpu-baseline", Device::Cpu},
      {"cpu-omp", Device::Cpu},         {"cpu-bvh", Device::Cpu},
      {"cpu-embree", Device::Cpu},      {"cpu-embree-packet", Device::Cpu},
      {"cuda-baseline", Device::Cuda},  {"cuda-fixed", Device::Cuda},
      {"cuda-iterative", Device::Cuda}, {"cuda-shared", Device::Cuda},
      {"cuda-bvh", Device::Cuda},       {"cuda-bvh-general", Device::Cuda},
      {"cuda-reference", Device::Cuda},
  };
  return list;
}

const KnownVariant* find_known_variant(const std::string& name) {
  for (const KnownVariant& v : known_variants())
    if (name == v.name) return &v;
  return nullptr;
}

std::vector<std::string> similar_variant_names(const std::string& name) {
  const size_t allowed = std::max<size_t>(3, name.size() / 3);
  size_t best = allowed + 1;
  std::vector<std::string> out;
  for (const KnownVariant& v : known_variants()) {
    size_t d = edit_distance(name, v.name);
    if (d > allowed || d > best) continue;
    if (d < best) out.clear();
    best = d;
    out.push_back(v.name);
  }
  return out;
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
