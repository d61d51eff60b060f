// cuda-bvh: our fast GPU variant, past the paper's conclusion (a BVH, compact records, less
// global memory traffic):
//   - the binned-SAH BVH of cpu-bvh (renderers/scene/bvh_build.h), or for large scenes the
//     LBVH built on the GPU (lbvh_build.h): 32-byte nodes read as two 16-byte loads through the
//     read-only path, children adjacent so both boxes of a step are one 64-byte line, near
//     child first, and shadow rays stop at their first occluder;
//   - no ray tree and no recursion: each ray carries the product of the weights on its path
//     (Tracer::trace_weighted), so a path without refraction needs no stack at all;
//   - one warp shades an 8 x 4 tile of pixels, so its 32 camera rays are neighbours;
//   - an experiment (RAYLAB_BVH_WIDTH=4): the SAH tree collapsed to four children a node and
//     traversed one lane a ray (bvh4_lane.h), for about half the steps;
//   - kernels compiled for feature sets (features.h): the scene's features pick, at run time,
//     the smallest compiled set that covers them, so a spheres-only scene runs no triangle code
//     and a scene without transparent materials no refraction code. cuda-bvh-general always
//     runs the kernel compiled for every feature, to measure what the specialisation gains.
#include <cuda_runtime.h>

#include <cstdlib>
#include <iterator>

#include "profiling/nvtx.h"
#include "renderers/core/bvh.h"
#include "renderers/core/bvh4_lane.h"
#include "renderers/cpu/bvh4_build.h"
#include "renderers/cuda/lbvh_build.h"
#include "renderers/cuda/paper_kernels.cuh"
#include "renderers/registry.h"
#include "renderers/scene/bvh_build.h"

namespace raylab {
namespace {

// From this many primitives the BVH is built on the GPU (RAYLAB_BVH_BUILDER=sah|lbvh|auto
// overrides). The host's SAH build grows as n log n on the CPU's cores, the LBVH's is a few
// passes over the primitives on the GPU; below this size the SAH tree, which renders faster
// (docs/fast-variants.md: about 2x on the CPU at 100k spheres), costs little to build.
constexpr uint64_t kLbvhFrom = 1u << 18;

// 8 x 4 pixels per warp, 4 warps per block stacked vertically: a block draws 8 x 16 pixels.
constexpr uint32_t kTileW = 8, kTileH = 4, kWarpsPerBlock = 4;
constexpr uint32_t kBlockW = kTileW, kBlockH = kTileH * kWarpsPerBlock;

// Where a warp's tiles come from. Static: one tile per warp, from its block and warp index.
// Persistent: a grid that fills the GPU once, each warp taking the next tile from a global
// counter until none are left, so warps whose paths end early take more tiles.
struct TileQueue {
  unsigned int* next = nullptr;  // null: static tiles
  uint32_t tiles_x = 0, tile_count = 0;
};

template <uint32_t Features, typename Accel>
__device__ __forceinline__ void render_tile(const SceneView& scene, const PixelJob& job,
                                            uint32_t tile_x, uint32_t tile_y, uint32_t lane) {
  const uint32_t x = tile_x * kTileW + lane % kTileW;
  const uint32_t y = tile_y * kTileH + lane / kTileW;
  uint64_t rays = 0;
  if (x < job.width && y < job.height) {
    const Vec3f c = render_pixel<Fp32, Accel, Features, PathWalk::Weighted>(
        scene, job.width, job.height, x, y, job.spp, job.max_depth, job.seed, &rays);
    job.framebuffer[size_t(y) * job.width + x] = {c.x, c.y, c.z};
  }
  // One atomic per warp instead of per thread.
  unsigned long long total = rays;
  for (int offset = 16; offset > 0; offset /= 2)
    total += __shfl_down_sync(0xffffffffu, total, offset);
  if (lane == 0 && total) atomicAdd(job.ray_counter, total);
}

// Blocks per SM asked of ptxas (__launch_bounds__'s second argument), which sets its register
// budget: 65536 / (128 threads x 4) = 128 registers. With the thread count alone, ptxas 13.0
// chooses its own budget, and since the spawning rules of intersect.h it chose 96 registers and
// spilled 352 bytes (the paper's set) and 616 (all features) where 128 registers spill 8 and
// 124 (ptxas -v, sm_90); 125-128 registers, no spills, before them. Other values are the
// occupancy experiment, RAYLAB_BVH_MIN_BLOCKS (kExperimentMinBlocks; 0: the thread count alone).
constexpr int kMinBlocks = 4;
constexpr int kExperimentMinBlocks[] = {0, 1, 6, 8};

// Accel: the traversal. BvhAccelT's stack is at least the tree's depth: kBvhStackSize for the SAH
// builder's trees, kLbvhStackSize for the GPU LBVH's. Each tree gets the kernel with its own, as
// the per-thread stack frame lives in local memory (ptxas -v, sm_90: 256 B more with the LBVH's).
// Bvh4LaneAccelT: the 4-wide tree's traversal (the width experiment).
template <uint32_t Features, int MinBlocks, typename Accel = BvhAccelT<Features, kBvhStackSize>>
__global__ void __launch_bounds__(32 * kWarpsPerBlock, MinBlocks)
    render_bvh(const SceneView* scene_ptr, PixelJob job, TileQueue queue) {
  const SceneView& scene = *scene_ptr;
  const uint32_t lane = threadIdx.x, warp = threadIdx.y;
  if (!queue.next) {
    render_tile<Features, Accel>(scene, job, blockIdx.x, blockIdx.y * kWarpsPerBlock + warp, lane);
    return;
  }
  for (;;) {
    unsigned int tile = 0;
    if (lane == 0) tile = atomicAdd(queue.next, 1u);
    tile = __shfl_sync(0xffffffffu, tile, 0);
    if (tile >= queue.tile_count) return;
    render_tile<Features, Accel>(scene, job, tile % queue.tiles_x, tile / queue.tiles_x, lane);
  }
}

using Kernel = void (*)(const SceneView*, PixelJob, TileQueue);

// The kernel for a feature set and a tree's stack depth.
template <uint32_t Features>
Kernel kernel_with_stack(bool lbvh_tree) {
  return lbvh_tree ? render_bvh<Features, kMinBlocks, BvhAccelT<Features, kLbvhStackSize>>
                   : render_bvh<Features, kMinBlocks>;
}

// The width experiment's kernels: the paper benchmark's set and the all-features one, over the
// SAH tree collapsed to four children a node.
Kernel wide_kernel(uint32_t set) {
  if (set == kSpheresMirrors)
    return render_bvh<kSpheresMirrors, kMinBlocks, Bvh4LaneAccelT<kSpheresMirrors>>;
  if (set == kAllFeatures)
    return render_bvh<kAllFeatures, kMinBlocks, Bvh4LaneAccelT<kAllFeatures>>;
  return nullptr;
}

// The kernel compiled for `set`, one of kSpecialisedFeatureSets (specialised_feature_set
// chooses it, as cpu-bvh's tracer is chosen).
template <size_t I = 0>
Kernel kernel_for(uint32_t set, bool lbvh_tree) {
  if constexpr (I == std::size(kSpecialisedFeatureSets)) {
    return kernel_with_stack<kAllFeatures>(lbvh_tree);
  } else {
    if (set == kSpecialisedFeatureSets[I])
      return kernel_with_stack<kSpecialisedFeatureSets[I]>(lbvh_tree);
    return kernel_for<I + 1>(set, lbvh_tree);
  }
}

// The occupancy experiment, compiled for the paper benchmark's set over the SAH tree only.
template <size_t I = 0>
Kernel min_blocks_kernel(int min_blocks) {
  if constexpr (I == std::size(kExperimentMinBlocks)) {
    return nullptr;
  } else {
    if (min_blocks == kExperimentMinBlocks[I])
      return render_bvh<kSpheresMirrors, kExperimentMinBlocks[I]>;
    return min_blocks_kernel<I + 1>(min_blocks);
  }
}

std::string describe_kernel(uint32_t set) {
  if (set == kAllFeatures) return "render_bvh<all features>";
  return "render_bvh<" + describe_features(set) + ">";
}

int env_int(const char* name, int fallback) {
  const char* v = std::getenv(name);
  return v && *v ? std::atoi(v) : fallback;
}

class CudaBvh final : public CudaRenderer {
 public:
  CudaBvh(const char* name, bool specialise) : CudaRenderer(name), specialise_(specialise) {}

 private:
  void prepare_variant(const Scene& scene) override {
    const uint64_t prims = scene.spheres.size() + scene.triangles.size();
    const char* builder = std::getenv("RAYLAB_BVH_BUILDER");
    const std::string choice = builder && *builder ? builder : "auto";
    if (choice != "auto" && choice != "sah" && choice != "lbvh")
      throw UnsupportedScene(name_ + ": RAYLAB_BVH_BUILDER is sah, lbvh or auto, not " + choice);
    gpu_build_ = choice == "lbvh" || (choice == "auto" && prims >= kLbvhFrom);
    kernel_set_ = specialise_ ? specialised_feature_set(scene.features()) : kAllFeatures;
    // The width experiment is refused before any tree is built for it.
    tree_width_ = env_int("RAYLAB_BVH_WIDTH", 2);
    if (tree_width_ != 2 && tree_width_ != 4)
      throw UnsupportedScene(name_ + ": RAYLAB_BVH_WIDTH is 2 or 4, not " +
                             std::to_string(tree_width_));
    if (tree_width_ == 4 && (gpu_build_ || !wide_kernel(kernel_set_)))
      throw UnsupportedScene(name_ +
                             ": RAYLAB_BVH_WIDTH=4 is compiled for the spheres-and-mirrors and "
                             "the all-features kernels over the SAH tree only");
    SceneView view = scene_.view();
    if (gpu_build_) {
      // RAYLAB_LBVH_LEAF_SIZE: primitives a leaf may hold (lbvh.h), an experiment knob.
      const int leaf = env_int("RAYLAB_LBVH_LEAF_SIZE", 1);
      if (leaf < 1 || leaf > int(kLbvhMaxLeafSize))
        throw UnsupportedScene(name_ + ": RAYLAB_LBVH_LEAF_SIZE is 1 to " +
                               std::to_string(kLbvhMaxLeafSize) + ", not " + std::to_string(leaf));
      lbvh_leaf_ = uint32_t(leaf);
      build_lbvh_on_gpu(scene_.view(), &lbvh_, lbvh_leaf_);
      attach_bvh(view, lbvh_.view());
    } else {
      {
        NvtxRange build("bvh build");
        bvh_ = build_bvh(scene);
      }
      NvtxRange upload("upload bvh");
      nodes_.upload(bvh_.nodes);
      prims_.upload(bvh_.prims);
      attach_bvh(view, {nodes_.get(), prims_.get(), uint32_t(bvh_.nodes.size())});
    }
    wide_ = {};
    if (tree_width_ == 4) {
      // The collapse keeps the binary tree's primitive list, so the leaves index prims_.
      NvtxRange collapse("bvh collapse to 4 wide");
      wide_ = collapse_bvh4(bvh_);
      nodes4_.upload(wide_.nodes);
      view.bvh4_nodes = nodes4_.get();
      view.bvh4_node_count = uint32_t(wide_.nodes.size());
    }
    view_.upload(std::vector<SceneView>{view});

    kernel_ = tree_width_ == 4 ? wide_kernel(kernel_set_) : kernel_for(kernel_set_, gpu_build_);
    kernel_name_ = describe_kernel(kernel_set_);
    if (gpu_build_) kernel_name_ += " lbvh stack";
    if (gpu_build_ && lbvh_leaf_ > 1) kernel_name_ += " leaves " + std::to_string(lbvh_leaf_);
    if (tree_width_ == 4) kernel_name_ += " 4-wide";
    // Experiment knobs (docs/fast-variants.md records what they measured).
    if (const char* knob = std::getenv("RAYLAB_BVH_MIN_BLOCKS"); knob && *knob) {
      char* end = nullptr;
      const long min_blocks = std::strtol(knob, &end, 10);
      if (*end != '\0' || min_blocks != kMinBlocks) {
        if (*end != '\0' || kernel_set_ != kSpheresMirrors || gpu_build_ || tree_width_ != 2 ||
            !min_blocks_kernel(int(min_blocks)))
          throw UnsupportedScene(name_ + ": RAYLAB_BVH_MIN_BLOCKS=" + knob +
                                 " is compiled for 0, 1, 4, 6 or 8, and other than 4 for the"
                                 " spheres-and-mirrors kernel over the binary SAH tree only");
        kernel_ = min_blocks_kernel(int(min_blocks));
        kernel_name_ += " min_blocks " + std::to_string(min_blocks);
      }
    }
    // Persistent warps by default: on the H200 they took 10.7 and 10.6 ms where static tiles
    // took 11.9 and 13.2 (scripts/bvh-experiments.sh, two runs, 2026-12-13): the static grid's
    // last wave leaves SMs idle (sm_efficiency 73%), as paths end at different depths.
    persistent_ = env_int("RAYLAB_BVH_PERSISTENT", 1) != 0;
    queue_ = {};
    if (persistent_) {
      tile_counter_.allocate(1);
      int device = 0, sms = 0, per_sm = 0;
      RAYLAB_CUDA_CHECK(cudaGetDevice(&device));
      RAYLAB_CUDA_CHECK(cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, device));
      RAYLAB_CUDA_CHECK(
          cudaOccupancyMaxActiveBlocksPerMultiprocessor(&per_sm, kernel_, 32 * kWarpsPerBlock, 0));
      persistent_blocks_ = uint32_t(sms) * uint32_t(per_sm > 0 ? per_sm : 1);
      queue_.next = tile_counter_.get();
      queue_.tiles_x = (width_ + kTileW - 1) / kTileW;
      queue_.tile_count = queue_.tiles_x * ((height_ + kTileH - 1) / kTileH);
      kernel_name_ += " persistent";
    }
  }

  void launch() override {
    const dim3 block(32, kWarpsPerBlock);
    const PixelJob job = pixel_job();
    if (persistent_) {
      RAYLAB_CUDA_CHECK(cudaMemsetAsync(tile_counter_.get(), 0, sizeof(unsigned int)));
      kernel_<<<persistent_blocks_, block>>>(view_.get(), job, queue_);
    } else {
      const dim3 grid((width_ + kBlockW - 1) / kBlockW, (height_ + kBlockH - 1) / kBlockH);
      kernel_<<<grid, block>>>(view_.get(), job, queue_);
    }
    RAYLAB_CUDA_CHECK_LAUNCH("render_bvh");
  }

  PrepareStats prepare_stats() const override {
    PrepareStats stats;
    if (gpu_build_) {
      stats.accel = "lbvh-gpu";
      stats.accel_build_ms = lbvh_.build_ms;
      stats.accel_nodes = lbvh_.node_count;
      stats.accel_bytes = lbvh_.nodes.bytes() + lbvh_.prims.bytes();
    } else if (tree_width_ == 4) {
      stats.accel = "sah-cpu-4wide";
      stats.accel_build_ms = bvh_.build_ms + wide_.collapse_ms;
      stats.accel_nodes = wide_.nodes.size();
      stats.accel_bytes = nodes4_.bytes() + prims_.bytes();
    } else {
      stats.accel = "sah-cpu";
      stats.accel_build_ms = bvh_.build_ms;
      stats.accel_nodes = bvh_.nodes.size();
      stats.accel_bytes = nodes_.bytes() + prims_.bytes();
    }
    stats.kernel = kernel_name_;
    return stats;
  }

  const bool specialise_;
  bool gpu_build_ = false;
  DeviceBvh lbvh_;
  uint32_t lbvh_leaf_ = 1;
  Bvh bvh_;
  DeviceBuffer<BvhNode> nodes_;
  DeviceBuffer<uint32_t> prims_;
  int tree_width_ = 2;  // RAYLAB_BVH_WIDTH: 4 traverses wide_, uploaded as nodes4_
  Bvh4 wide_;
  DeviceBuffer<Bvh4Node> nodes4_;
  DeviceBuffer<SceneView> view_;  // the scene with its BVH, read through a pointer (cuda_fixed.cu)
  Kernel kernel_ = nullptr;
  uint32_t kernel_set_ = kAllFeatures;
  std::string kernel_name_;
  bool persistent_ = false;
  uint32_t persistent_blocks_ = 0;
  TileQueue queue_;
  DeviceBuffer<unsigned int> tile_counter_;
};

}  // namespace

void register_cuda_bvh(Registry& registry) {
  registry.add({"cuda-bvh",
                "ours: SAH BVH, iterative weighted paths, warp tiles, kernel specialised to the "
                "scene's features",
                Device::Cuda, "fp32", ~0u, kWeightedMaxDepth,
                [] { return std::make_unique<CudaBvh>("cuda-bvh", true); }});
  registry.add({"cuda-bvh-general",
                "cuda-bvh with the kernel compiled for every feature (measures the specialisation)",
                Device::Cuda, "fp32", ~0u, kWeightedMaxDepth,
                [] { return std::make_unique<CudaBvh>("cuda-bvh-general", false); }});
}

}  // namespace raylab
