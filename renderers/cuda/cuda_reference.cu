// cuda-reference: the double-precision reference on the GPU. The shared tracer in Fp64 over
// the binned-SAH BVH that `reference` traverses on the CPU (the same host build, so the same
// tree), compiled for every feature, one warp per 8 x 4 tile of pixels, each ray path walked
// iteratively (Tracer::trace_weighted: no recursion, so no device stack to size for fp64
// frames). What it draws is `reference`'s image: the same rays, the same random numbers, the
// same double arithmetic; only nvcc's fused multiply-adds (one rounding where the CPU rounds
// twice), CUDA's pow and the weighted walk's reassociated sum differ, by about 1e-16 relative,
// except where such a difference flips a discrete decision (a shadow ray grazing a
// silhouette). tests/gpu/cuda_reference_test.cpp measures both.
//
// Why: a converged reference (1024 samples per pixel and more at the paper's 1280 x 720) takes
// hours in double on a CPU; Hopper runs fp64 at half its fp32 rate (34 against 67 TFLOP/s on an
// H100 SXM), so the same image takes minutes here. Experiments name it in references.converged.
//
// This is the one CUDA variant that is meant to be fp64: scripts/check-no-fp64.sh exempts it
// by name (and checks that it does compute in double).
#include <cuda_runtime.h>

#include <vector>

#include "profiling/nvtx.h"
#include "renderers/core/bvh.h"
#include "renderers/cuda/paper_kernels.cuh"
#include "renderers/registry.h"
#include "renderers/scene/bvh_build.h"

namespace raylab {
namespace {

// 8 x 4 pixels per warp (neighbouring camera rays, as cuda-bvh), 2 warps per block: fp64 paths
// hold twice the registers of fp32 ones.
constexpr uint32_t kTileW = 8, kTileH = 4, kWarpsPerBlock = 2;

struct ReferenceJob {
  uint32_t width, height, spp, max_depth;
  uint64_t seed;
  DevicePixel* framebuffer;  // the float image every variant gives
  Vec3d* framebuffer_fp64;   // the same pixels before rounding to float
  unsigned long long* ray_counter;
};

__global__ void __launch_bounds__(32 * kWarpsPerBlock)
    render_reference(const SceneView* scene_ptr, ReferenceJob job) {
  const SceneView& scene = *scene_ptr;
  const uint32_t lane = threadIdx.x;
  const uint32_t tile_y = blockIdx.y * kWarpsPerBlock + threadIdx.y;
  const uint32_t x = blockIdx.x * kTileW + lane % kTileW;
  const uint32_t y = tile_y * kTileH + lane / kTileW;
  uint64_t rays = 0;
  if (x < job.width && y < job.height) {
    const Vec3d c = render_pixel<Fp64, BvhAccelT<kAllFeatures, kBvhStackSize>, kAllFeatures,
                                 PathWalk::Weighted>(scene, job.width, job.height, x, y, job.spp,
                                                     job.max_depth, job.seed, &rays);
    const size_t i = size_t(y) * job.width + x;
    job.framebuffer_fp64[i] = c;
    // Rounded to nearest, as the CPU reference's float(c.x).
    job.framebuffer[i] = {__double2float_rn(c.x), __double2float_rn(c.y), __double2float_rn(c.z)};
  }
  unsigned long long total = rays;
  for (int offset = 16; offset > 0; offset /= 2)
    total += __shfl_down_sync(0xffffffffu, total, offset);
  if (lane == 0 && total) atomicAdd(job.ray_counter, total);
}

class CudaReference final : public CudaRenderer {
 public:
  CudaReference() : CudaRenderer("cuda-reference") {}

  RenderStats render(Image& image) override {
    RenderStats stats = CudaRenderer::render(image);
    NvtxRange download("download fp64");
    fp64_.resize(framebuffer_fp64_.size());
    framebuffer_fp64_.download(fp64_.data(), fp64_.size());
    return stats;
  }
  const std::vector<Vec3d>* last_frame_fp64() const override { return &fp64_; }

  PrepareStats prepare_stats() const override {
    PrepareStats stats;
    stats.accel = "sah-cpu";
    stats.accel_build_ms = bvh_.build_ms;
    stats.accel_nodes = bvh_.nodes.size();
    stats.accel_bytes = nodes_.bytes() + prims_.bytes();
    stats.kernel = "render_reference<fp64, all features>";
    return stats;
  }

 private:
  void prepare_variant(const Scene& scene) override {
    {
      NvtxRange build("bvh build");
      bvh_ = build_bvh(scene);
    }
    NvtxRange upload("upload bvh");
    nodes_.upload(bvh_.nodes);
    prims_.upload(bvh_.prims);
    SceneView view = scene_.view();
    attach_bvh(view, {nodes_.get(), prims_.get(), uint32_t(bvh_.nodes.size())});
    view_.upload(std::vector<SceneView>{view});
    framebuffer_fp64_.allocate(size_t(width_) * height_);
  }

  void launch() override {
    const dim3 block(32, kWarpsPerBlock);
    const uint32_t tiles_y = (height_ + kTileH - 1) / kTileH;
    const dim3 grid((width_ + kTileW - 1) / kTileW,
                    (tiles_y + kWarpsPerBlock - 1) / kWarpsPerBlock);
    const ReferenceJob job{width_,
                           height_,
                           settings_.spp,
                           settings_.max_depth,
                           settings_.seed,
                           framebuffer_.get(),
                           framebuffer_fp64_.get(),
                           ray_counter_.get()};
    render_reference<<<grid, block>>>(view_.get(), job);
    RAYLAB_CUDA_CHECK_LAUNCH("render_reference");
  }

  Bvh bvh_;
  DeviceBuffer<BvhNode> nodes_;
  DeviceBuffer<uint32_t> prims_;
  DeviceBuffer<SceneView> view_;  // the scene with its BVH, read through a pointer (cuda_fixed.cu)
  DeviceBuffer<Vec3d> framebuffer_fp64_;
  std::vector<Vec3d> fp64_;
};

}  // namespace

void register_cuda_reference(Registry& registry) {
  registry.add({"cuda-reference",
                "the fp64 reference on the GPU: the shared tracer in double over the SAH BVH, "
                "iterative paths; reference's image to about 1e-16 (converged references)",
                Device::Cuda, "fp64", ~0u, kWeightedMaxDepth,
                [] { return std::make_unique<CudaReference>(); }});
}

}  // namespace raylab
