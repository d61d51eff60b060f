// cuda-fixed: the paper's "CUDA Baseline + fixes" (section 4.3). The baseline with only its two
// mistakes fixed: no double precision anywhere (scripts/check-no-fp64.sh checks the SASS), and
// one framebuffer write per pixel.
#include "renderers/cuda/carveout_override.h"
#include "renderers/cuda/paper_kernels.cuh"
#include "renderers/cuda/recursion_stack.h"
#include "renderers/registry.h"

namespace raylab {
namespace {

// The scene comes as a pointer to a device-memory SceneView, as the paper's kernel took its
// arrays. Not as a by-value kernel parameter bound to the recursive trace's reference: CUDA 13.0's
// ptxas at -O1 and above miscompiles that (issue 5, measured on H100 and H200): from the second
// sample on, at depth 3 and more, 1.6% of the rays are lost and 3% of the pixels are wrong,
// while -O0, a pointer to device memory, or a forced local copy are all exact.
// The agreement tests with several samples at depth 3+ (tests/gpu/cuda_variants_test.cpp) catch it.
__global__ void render_fixed(const SceneView* scene, PixelJob job) {
  const uint32_t x = blockIdx.x * blockDim.x + threadIdx.x;
  const uint32_t y = blockIdx.y * blockDim.y + threadIdx.y;
  if (x >= job.width || y >= job.height) return;
  uint64_t rays = 0;
  const Vec3f c = render_pixel<Fp32>(*scene, job.width, job.height, x, y, job.spp, job.max_depth,
                                     job.seed, &rays);
  job.framebuffer[size_t(y) * job.width + x] = {c.x, c.y, c.z};
  add_rays(job.ray_counter, rays);
}

class CudaFixed final : public CudaRenderer {
 public:
  CudaFixed() : CudaRenderer("cuda-fixed") {}

 private:
  void prepare_variant(const Scene& /*scene*/) override {
    set_recursion_stack(name_, settings_.max_depth, render_fixed);
    apply_carveout_override(render_fixed);
  }
  void launch() override {
    render_fixed<<<paper_grid(width_, height_), paper_block()>>>(scene_.device_view(), pixel_job());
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
