// The renderer contract every variant implements (docs/design.md, "Renderer contract").
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "renderers/core/image.h"
#include "renderers/scene/scene.h"

namespace raylab {

struct RenderSettings {
  uint32_t width = 0;  // 0: the scene camera's resolution
  uint32_t height = 0;
  uint32_t spp = 1;        // samples per pixel; 1 = one ray through the pixel centre
  uint32_t max_depth = 5;  // rays in a path: 1 = camera rays only, no reflection/refraction
  uint64_t seed = 1;
  int threads = 0;  // CPU variants: 0 = OMP_NUM_THREADS or all cores
  // Called now and then with the fraction done, from the rendering thread (CPU variants).
  std::function<void(double)> progress;
};

struct RenderStats {
  double render_ms = 0;   // wall time of render() on the host
  double kernel_ms = -1;  // GPU variants: render kernels by CUDA events; -1 on the CPU
  uint64_t rays = 0;      // camera + secondary + shadow rays traced
};

// What prepare() did besides the upload, for variants with an acceleration structure or a
// choice of kernels; recorded beside the timings.
struct PrepareStats {
  std::string accel;           // e.g. "sah-cpu", "lbvh-gpu"; empty without one
  double accel_build_ms = -1;  // the acceleration structure's build alone
  uint64_t accel_nodes = 0;
  uint64_t accel_bytes = 0;
  std::string kernel;  // the kernel chosen for the scene, where the variant chooses
};

// What a scene asks of a variant that the variant cannot do.
class UnsupportedScene : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class Renderer {
 public:
  virtual ~Renderer() = default;
  // Build acceleration structures, upload: timed separately from render().
  virtual void prepare(const Scene& scene, const RenderSettings& settings) = 0;
  // The measured work: one frame into `image` (resized to the settings' resolution).
  virtual RenderStats render(Image& image) = 0;
  // After prepare(): the build and the kernel chosen.
  virtual PrepareStats prepare_stats() const { return {}; }
  // After render(), for the double-precision variants (reference, cuda-reference): the frame's
  // pixels before their rounding to the float image, row 0 first. Null for the others.
  virtual const std::vector<Vec3d>* last_frame_fp64() const { return nullptr; }
};

}  // namespace raylab
