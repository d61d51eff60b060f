#include "experiments/references.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include "renderers/core/image_io.h"
#include "renderers/registry.h"

namespace raylab {

namespace {

// An exclusive flock on FOLDER/.lock for as long as it lives. The lock goes with the process,
// so a worker killed mid-render does not leave the others waiting.
class FolderLock {
 public:
  explicit FolderLock(const std::string& folder) {
    std::string path = folder + "/.lock";
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) throw std::runtime_error(path + ": cannot open: " + std::strerror(errno));
    while (::flock(fd_, LOCK_EX) != 0) {
      if (errno == EINTR) continue;
      int err = errno;
      ::close(fd_);
      throw std::runtime_error(path + ": cannot lock: " + std::strerror(err));
    }
  }
  ~FolderLock() { ::close(fd_); }
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace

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
    auto read_cached = [&]() -> bool {
      if (!fs::exists(path)) return false;
      Image cached = read_pfm(path);
      if (cached.width != settings.width || cached.height != settings.height) return false;
      out.image = &(images_[k] = std::move(cached));
      return true;
    };
    if (read_cached()) return out;
    // The workers of a multi-GPU run share this folder: one renders a reference while the
    // others wait for it, then read its file, rather than each rendering it again.
    fs::create_directories(folder_);
    FolderLock lock(folder_);
    if (read_cached()) return out;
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
    // Written under another name first, so a kill mid-write never leaves a torn cache entry.
    std::string tmp = path + ".tmp" + std::to_string(::getpid()) + ".pfm";
    write_pfm(image, tmp);
    fs::rename(tmp, path);
    out.image = &(images_[k] = std::move(image));
  } catch (const std::exception& e) {
    out.error = "reference " + variant + ": " + e.what();
    failures_[k] = out.error;
    out.image = nullptr;
  }
  return out;
}

}  // namespace raylab
