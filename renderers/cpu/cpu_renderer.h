// The CPU variants: one pixel loop over the shared tracer, single-threaded or OpenMP, in the
// arithmetic the variant names, over the Accel it names (BruteForce; BvhAccel, for which
// prepare() builds the BVH; EmbreeAccel in embree_accel.h). A variant file only picks the
// template arguments: also whether the tracer is compiled once for every feature or once per
// feature set, picked at prepare() by the scene's features (CpuKernels), and how a sample's
// ray tree is walked (PathWalk, tracer.h).
#pragma once

#include <omp.h>

#include <atomic>
#include <chrono>
#include <iterator>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "profiling/nvtx.h"
#include "renderers/core/bvh.h"
#include "renderers/core/tracer.h"
#include "renderers/cpu/bvh4.h"
#include "renderers/cpu/bvh4_build.h"
#include "renderers/cpu/bvh8_packet.h"
#include "renderers/cpu/tile_tracer.h"
#include "renderers/renderer.h"
#include "renderers/scene/bvh_build.h"

namespace raylab {

enum class CpuThreading { Single, OpenMP };

// General: one tracer, compiled for every feature. Specialised: one per kSpecialisedFeatureSets
// entry; prepare() picks specialised_feature_set(scene's features), and PrepareStats::kernel names
// it.
enum class CpuKernels { General, Specialised };

// The Accel a tracer compiled for `Features` traverses with: an Accel whose primitive tests take
// the feature set (BvhAccelT leaves the triangle test out of a spheres-only set) names its form
// for a set here; any other is the same for every set.
template <typename Accel, uint32_t Features>
struct AccelForFeatures {
  using type = Accel;
};
template <uint32_t Features>
struct AccelForFeatures<BvhAccel, Features> {
  using type = BvhAccelT<Features>;
};
template <uint32_t Features>
struct AccelForFeatures<Bvh4Accel, Features> {
  using type = Bvh4AccelT<Features>;
};
template <uint32_t Features>
struct AccelForFeatures<Bvh4PacketAccel, Features> {
  using type = Bvh4PacketAccelT<Features>;
};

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

// Bvh4Accel: the binned-SAH BVH collapsed to wide nodes (renderers/cpu/bvh4.h), found through
// the view's host_accel, which points at `tree`. `width` 4: the 4-wide tree, SSE; 8: the 8-wide
// one, AVX2 (build() throws std::runtime_error on a CPU without it); 0: 8 where the CPU has
// AVX2, else 4.
template <>
struct AccelStructure<Bvh4Accel> {
  uint32_t width = 0;
  Bvh4 bvh4;
  Bvh4View tree;

  void build(const Scene& scene, SceneView& view) {
    NvtxRange range("bvh4 build");
    const bool avx2 = cpu_has_avx2();
    if (width == 8 && !avx2)
      throw std::runtime_error("the 8-wide BVH needs AVX2, which this CPU lacks");
    const bool eight = width == 8 || (width == 0 && avx2);
    bvh4 = build_bvh4(scene, eight);
    tree = bvh4.view();
    view.host_accel = &tree;
  }
  bool eight() const { return tree.nodes8 != nullptr; }
  PrepareStats stats() const {
    PrepareStats s;
    s.accel = eight() ? "sah-cpu-8wide-avx2" : "sah-cpu-4wide-sse";
    s.accel_build_ms = bvh4.build_ms;
    s.accel_nodes = eight() ? bvh4.nodes8.size() : bvh4.nodes.size();
    s.accel_bytes =
        (eight() ? bvh4.nodes8.size() * sizeof(Bvh8Node) : bvh4.nodes.size() * sizeof(Bvh4Node)) +
        bvh4.prims.size() * sizeof(uint32_t);
    return s;
  }
};

// Bvh4PacketAccel: the same trees, traced in packets where the tree is 8-wide (bvh8_packet.h).
template <>
struct AccelStructure<Bvh4PacketAccel> : AccelStructure<Bvh4Accel> {};

template <typename P, CpuThreading Threading, typename Accel = BruteForce,
          CpuKernels Kernels = CpuKernels::General, PathWalk Walk = PathWalk::Recursive>
class CpuRenderer final : public Renderer {
 public:
  using Real = typename P::Real;
  // render_pixel (tracer.h) compiled for one feature set.
  using PixelFn = Vec3<Real> (*)(const SceneView&, uint32_t, uint32_t, uint32_t, uint32_t, uint32_t,
                                 uint32_t, uint64_t, uint64_t*);

  // TileTracer::render compiled for one feature set.
  using TileFn = void (*)(const SceneView&, uint32_t, uint32_t, uint32_t, uint32_t, uint32_t,
                          uint32_t, uint64_t, Vec3<Real>*, uint64_t*);

  explicit CpuRenderer(const char* name) : name_(name) {}

  void prepare(const Scene& scene, const RenderSettings& settings) override {
    NvtxRange range(std::string(name_) + " prepare");
    view_ = scene.view();
    settings_ = settings;
    width_ = settings.width ? settings.width : scene.camera.width;
    height_ = settings.height ? settings.height : scene.camera.height;
    accel_.build(scene, view_);
    kernel_set_ = Kernels == CpuKernels::Specialised ? specialised_feature_set(scene.features())
                                                     : kAllFeatures;
    pixel_ = pixel_fn_for(kernel_set_);
    tile_ = tile_fn_for(kernel_set_);
    if constexpr (TracesPacketTiles<Accel>::value)
      if (!Accel::traces_packets(view_)) tile_ = nullptr;
  }

  // The feature set the tracer was compiled for, as prepare() picked it.
  uint32_t kernel_set() const { return kernel_set_; }

  // Wall time of the acceleration structure's build in the last prepare(); 0 without one.
  double accel_build_ms() const {
    const PrepareStats stats = accel_.stats();
    return stats.accel.empty() ? 0 : stats.accel_build_ms;
  }
  const AccelStructure<Accel>& accel() const { return accel_; }
  AccelStructure<Accel>& accel() { return accel_; }  // its options, before prepare()
  const Bvh& bvh() const requires std::is_same_v<Accel, BvhAccel> { return accel_.bvh; }
  const std::vector<Vec3d>* last_frame_fp64() const override { return kFp64 ? &fp64_ : nullptr; }
  PrepareStats prepare_stats() const override {
    PrepareStats stats = accel_.stats();
    if (Kernels == CpuKernels::Specialised) {
      stats.kernel = "render_pixel<" +
                     (kernel_set_ == kAllFeatures ? std::string("all features")
                                                  : describe_features(kernel_set_)) +
                     (Walk == PathWalk::Weighted ? ">, weighted walk" : ">, recursive walk");
    }
    return stats;
  }

  RenderStats render(Image& image) override {
    NvtxRange range(std::string(name_) + " render");
    image.resize(width_, height_);
    if constexpr (kFp64) fp64_.assign(size_t(width_) * height_, Vec3d{});
    const auto start = std::chrono::steady_clock::now();
    const uint64_t pixel_count = uint64_t(width_) * height_;
    uint64_t rays = 0;
    std::atomic<uint64_t> done{0};
    const auto report = [&](uint64_t finished) {
      if (settings_.progress && finished % 4096 == 0)
        settings_.progress(double(finished) / pixel_count);
    };
    if (tile_) {
      render_tiles(image, &rays, report);
    } else if constexpr (Threading == CpuThreading::OpenMP) {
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
  static constexpr bool kFp64 = std::is_same_v<Real, double>;

  // The image in tiles of kTileWidth x kTileHeight pixels (tile_tracer.h), OpenMP over tiles.
  template <typename Report>
  void render_tiles(Image& image, uint64_t* total_rays, const Report& report) {
    const uint32_t tiles_x = (width_ + kTileWidth - 1) / kTileWidth;
    const uint64_t tile_count = uint64_t(tiles_x) * ((height_ + kTileHeight - 1) / kTileHeight);
    const uint64_t pixel_count = uint64_t(width_) * height_;
    const int threads = Threading == CpuThreading::OpenMP
                            ? (settings_.threads > 0 ? settings_.threads : omp_get_max_threads())
                            : 1;
    uint64_t rays = 0;
    std::atomic<uint64_t> done{0};
#pragma omp parallel for schedule(dynamic, 8) reduction(+ : rays) num_threads(threads)
    for (int64_t index = 0; index < int64_t(tile_count); ++index) {
      const uint32_t x0 = uint32_t(uint64_t(index) % tiles_x) * kTileWidth;
      const uint32_t y0 = uint32_t(uint64_t(index) / tiles_x) * kTileHeight;
      Vec3<Real> colour[kPacketWidth];
      tile_(view_, width_, height_, x0, y0, settings_.spp, settings_.max_depth, settings_.seed,
            colour, &rays);
      uint32_t pixels = 0;
      for (uint32_t lane = 0; lane < kPacketWidth; ++lane) {
        const uint32_t x = x0 + lane % kTileWidth, y = y0 + lane / kTileWidth;
        if (x >= width_ || y >= height_) continue;
        const Vec3<Real>& c = colour[lane];
        image.pixels[uint64_t(y) * width_ + x] = Vec3f(float(c.x), float(c.y), float(c.z));
        ++pixels;
      }
      const uint64_t before = done.fetch_add(pixels, std::memory_order_relaxed);
      // One report a 4096 pixels, as the pixel loop's.
      if (omp_get_thread_num() == 0 && (before + pixels) / 4096 != before / 4096)
        report((before + pixels) / 4096 * 4096);
    }
    (void)pixel_count;
    *total_rays += rays;
  }

  // Threads write distinct pixels of image and fp64_, both sized before the loop.
  void shade(Image& image, uint64_t index, uint64_t* rays) {
    const uint32_t x = uint32_t(index % width_), y = uint32_t(index / width_);
    const auto c = pixel_(view_, width_, height_, x, y, settings_.spp, settings_.max_depth,
                          settings_.seed, rays);
    image.pixels[index] = Vec3f(float(c.x), float(c.y), float(c.z));
    if constexpr (kFp64) fp64_[index] = c;
  }

  template <size_t I = 0>
  static PixelFn pixel_fn_for(uint32_t set) {
    if constexpr (Kernels == CpuKernels::General || I == std::size(kSpecialisedFeatureSets)) {
      return &render_pixel<P, typename AccelForFeatures<Accel, kAllFeatures>::type, kAllFeatures,
                           Walk>;
    } else {
      constexpr uint32_t kSet = kSpecialisedFeatureSets[I];
      if (set == kSet)
        return &render_pixel<P, typename AccelForFeatures<Accel, kSet>::type, kSet, Walk>;
      return pixel_fn_for<I + 1>(set);
    }
  }

  // The tile tracer for an Accel with packet queries (TracesPacketTiles) in float; else null,
  // and render() goes pixel by pixel.
  template <size_t I = 0>
  static TileFn tile_fn_for(uint32_t set) {
    if constexpr (!std::is_same_v<Real, float> ||
                  !TracesPacketTiles<typename AccelForFeatures<Accel, kAllFeatures>::type>::value) {
      return nullptr;
    } else if constexpr (Kernels == CpuKernels::General ||
                         I == std::size(kSpecialisedFeatureSets)) {
      return &TileTracer<P, typename AccelForFeatures<Accel, kAllFeatures>::type,
                         kAllFeatures>::render;
    } else {
      constexpr uint32_t kSet = kSpecialisedFeatureSets[I];
      if (set == kSet)
        return &TileTracer<P, typename AccelForFeatures<Accel, kSet>::type, kSet>::render;
      return tile_fn_for<I + 1>(set);
    }
  }

  const char* name_;
  PixelFn pixel_ = nullptr;
  TileFn tile_ = nullptr;
  uint32_t kernel_set_ = kAllFeatures;
  SceneView view_;
  AccelStructure<Accel> accel_;  // what view_'s acceleration fields point into
  RenderSettings settings_;
  uint32_t width_ = 0, height_ = 0;
  std::vector<Vec3d> fp64_;  // the last frame before rounding, in the fp64 variants
};

}  // namespace raylab
