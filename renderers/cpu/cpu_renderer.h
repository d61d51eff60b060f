// The CPU variants: one pixel loop over the shared tracer, single-threaded or OpenMP, in the
// arithmetic the variant names, over the Accel it names (BruteForce; BvhAccel, for which
// prepare() builds the BVH; EmbreeAccel in embree_accel.h). A variant file only picks the
// template arguments.
#pragma once

#include <omp.h>

#include <atomic>
#include <chrono>
#include <type_traits>

#include "profiling/nvtx.h"
#include "renderers/core/bvh.h"
#include "renderers/core/tracer.h"
#include "renderers/renderer.h"
#include "renderers/scene/bvh_build.h"

namespace raylab {

enum class CpuThreading { Single, OpenMP };

// What prepare() builds for an Accel and attaches to the view the tracer reads. The primary
// template is for BruteForce: nothing to build. Another Accel specialises it (before its
// CpuRenderer is instantiated) with the same two members.
template <typename Accel>
struct AccelStructure {
  void build(const Scene&, SceneView&) {}
  PrepareStats stats() const { return {}; }
};

// BvhAccel: the binned-SAH BVH, found through the view's bvh_* fields.
template <>
struct AccelStructure<BvhAccel> {
  Bvh bvh;

  void build(const Scene& scene, SceneView& view) {
    NvtxRange range("bvh build");
    bvh = build_bvh(scene);
    attach_bvh(view, bvh.view());
  }
  PrepareStats stats() const {
    PrepareStats s;
    s.accel = "sah-cpu";
    s.accel_build_ms = bvh.build_ms;
    s.accel_nodes = bvh.nodes.size();
    s.accel_bytes = bvh.nodes.size() * sizeof(BvhNode) + bvh.prims.size() * sizeof(uint32_t);
    return s;
  }
};

template <typename P, CpuThreading Threading, typename Accel = BruteForce>
class CpuRenderer final : public Renderer {
 public:
  explicit CpuRenderer(const char* name) : name_(name) {}

  void prepare(const Scene& scene, const RenderSettings& settings) override {
    NvtxRange range(std::string(name_) + " prepare");
    view_ = scene.view();
    settings_ = settings;
    width_ = settings.width ? settings.width : scene.camera.width;
    height_ = settings.height ? settings.height : scene.camera.height;
    accel_.build(scene, view_);
  }

  // Wall time of the acceleration structure's build in the last prepare(); 0 without one.
  double accel_build_ms() const {
    const PrepareStats stats = accel_.stats();
    return stats.accel.empty() ? 0 : stats.accel_build_ms;
  }
  const AccelStructure<Accel>& accel() const { return accel_; }
  const Bvh& bvh() const requires std::is_same_v<Accel, BvhAccel> { return accel_.bvh; }
  PrepareStats prepare_stats() const override { return accel_.stats(); }

  RenderStats render(Image& image) override {
    NvtxRange range(std::string(name_) + " render");
    image.resize(width_, height_);
    const auto start = std::chrono::steady_clock::now();
    const uint64_t pixel_count = uint64_t(width_) * height_;
    uint64_t rays = 0;
    std::atomic<uint64_t> done{0};
    const auto report = [&](uint64_t finished) {
      if (settings_.progress && finished % 4096 == 0)
        settings_.progress(double(finished) / pixel_count);
    };
    if constexpr (Threading == CpuThreading::OpenMP) {
      const int threads = settings_.threads > 0 ? settings_.threads : omp_get_max_threads();
#pragma omp parallel for schedule(dynamic, 64) reduction(+ : rays) num_threads(threads)
      for (int64_t index = 0; index < int64_t(pixel_count); ++index) {
        shade(image, uint64_t(index), &rays);
        const uint64_t finished = done.fetch_add(1, std::memory_order_relaxed) + 1;
        if (omp_get_thread_num() == 0) report(finished);
      }
    } else {
      for (uint64_t index = 0; index < pixel_count; ++index) {
        shade(image, index, &rays);
        report(index + 1);
      }
    }
    RenderStats stats;
    stats.render_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    stats.rays = rays;
    return stats;
  }

 private:
  void shade(Image& image, uint64_t index, uint64_t* rays) const {
    const uint32_t x = uint32_t(index % width_), y = uint32_t(index / width_);
    const auto c = render_pixel<P, Accel>(view_, width_, height_, x, y, settings_.spp,
                                          settings_.max_depth, settings_.seed, rays);
    image.pixels[index] = Vec3f(float(c.x), float(c.y), float(c.z));
  }

  const char* name_;
  SceneView view_;
  AccelStructure<Accel> accel_;  // what view_'s acceleration fields point into
  RenderSettings settings_;
  uint32_t width_ = 0, height_ = 0;
};

}  // namespace raylab
