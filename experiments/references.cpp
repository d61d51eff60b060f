#include "experiments/references.h"

#include <cctype>
#include <chrono>
#include <filesystem>

#include "renderers/core/image_io.h"
#include "renderers/registry.h"

namespace raylab {

std::string file_name_from_id(const std::string& id) {
  std::string name;
  for (char c : id) {
    bool safe = std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.';
    name += c == '=' ? '-' : c == ';' ? '_' : safe ? c : '_';
  }
  return name;
}

ReferenceCache::ReferenceCache(std::string folder, ReferenceSpec spec)
    : folder_(std::move(folder)), spec_(std::move(spec)) {}

RenderSettings ReferenceCache::same_seed_settings(const RenderSettings& point) {
  RenderSettings s = point;
  s.threads = 0;  // the reference is the same image whatever thread count the point used
  return s;
}

RenderSettings ReferenceCache::converged_settings(const RenderSettings& point) const {
  RenderSettings s = same_seed_settings(point);
  s.spp = spec_.converged_spp;
  s.seed = spec_.converged_seed;
  return s;
}

const std::string& ReferenceCache::converged_variant() const {
  return spec_.converged_variant.empty() ? spec_.variant : spec_.converged_variant;
}

std::string ReferenceCache::key(const std::string& variant, const std::string& scene_key,
                                const RenderSettings& s) const {
  return "ref-" + variant + ";" + scene_key + ";width=" + std::to_string(s.width) +
         ";height=" + std::to_string(s.height) + ";spp=" + std::to_string(s.spp) +
         ";depth=" + std::to_string(s.max_depth) + ";seed=" + std::to_string(s.seed);
}

ReferenceImage ReferenceCache::same_seed(const std::string& scene_key, const Scene& scene,
                                         const RenderSettings& settings) {
  return get(spec_.variant, scene_key, scene, same_seed_settings(settings));
}

ReferenceImage ReferenceCache::converged(const std::string& scene_key, const Scene& scene,
                                         const RenderSettings& settings) {
  return get(converged_variant(), scene_key, scene, converged_settings(settings));
}

void ReferenceCache::forget_in_memory() {
  images_.clear();
}

ReferenceImage ReferenceCache::get(const std::string& variant, const std::string& scene_key,
                                   const Scene& scene, const RenderSettings& settings) {
  const std::string k = key(variant, scene_key, settings);
  ReferenceImage out;
  if (auto f = failures_.find(k); f != failures_.end()) {
    out.error = f->second;
    return out;
  }
  if (auto it = images_.find(k); it != images_.end()) {
    out.image = &it->second;
    return out;
  }
  namespace fs = std::filesystem;
  const std::string path = (fs::path(folder_) / (file_name_from_id(k) + ".pfm")).string();
  try {
    if (fs::exists(path)) {
      Image cached = read_pfm(path);
      if (cached.width == settings.width && cached.height == settings.height) {
        out.image = &(images_[k] = std::move(cached));
        return out;
      }
    }
    const VariantInfo& info = Registry::instance().get(variant);
    check_supported(info, scene, settings);
    auto renderer = info.create();
    renderer->prepare(scene, settings);
    Image image;
    auto start = std::chrono::steady_clock::now();
    renderer->render(image);
    out.render_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    out.rendered_now = true;
    fs::create_directories(folder_);
    // Written under another name first, so a kill mid-write never leaves a torn cache entry.
    write_pfm(image, path + ".tmp.pfm");
    fs::rename(path + ".tmp.pfm", path);
    out.image = &(images_[k] = std::move(image));
  } catch (const std::exception& e) {
    out.error = "reference " + variant + ": " + e.what();
    failures_[k] = out.error;
    out.image = nullptr;
  }
  return out;
}

}  // namespace raylab
