// cuda-fixed: the paper's "CUDA Baseline + fixes" (section 4.3). The baseline with only its two
// mistakes fixed: no double precision anywhere (scripts/check-no-fp64.sh checks the SASS), and
// one framebuffer write per pixel.
#include "renderers/cuda/paper_kernels.cuh"
#include "renderers/cuda/recursion_stack.h"
#include "renderers/registry.h"

namespace raylab {
namespace {

__global__ void render_fixed(SceneView scene, PixelJob job) {
  const uint32_t x = blockIdx.x * blockDim.x + threadIdx.x;
  const uint32_t y = blockIdx.y * blockDim.y + threadIdx.y;
  if (x >= job.width || y >= job.height) return;
  uint64_t rays = 0;
  const Vec3f c = render_pixel<Fp32>(scene, job.width, job.height, x, y, job.spp, job.max_depth,
                                     job.seed, &rays);
  job.framebuffer[size_t(y) * job.width + x] = {c.x, c.y, c.z};
  add_rays(job.ray_counter, rays);
}

class CudaFixed final : public CudaRenderer {
 public:
  CudaFixed() : CudaRenderer("cuda-fixed") {}

 private:
  void prepare_variant() override { set_recursion_stack(name_, settings_.max_depth, render_fixed); }
  void launch() override {
    render_fixed<<<paper_grid(width_, height_), paper_block()>>>(
        scene_.view(), PixelJob{width_, height_, settings_.spp, settings_.max_depth, settings_.seed,
                                framebuffer_.get(), ray_counter_.get()});
    RAYLAB_CUDA_CHECK_LAUNCH("render_fixed");
  }
};

}  // namespace

void register_cuda_fixed(Registry& registry) {
  registry.add({"cuda-fixed",
                "the paper's CUDA baseline + fixes: recursive, fp32 only, one framebuffer write",
                Device::Cuda, "fp32", ~0u, kMaxRecursiveDepth,
                [] { return std::make_unique<CudaFixed>(); }});
}

}  // namespace raylab
