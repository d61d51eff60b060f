// cuda-baseline: the paper's section 4, a near 1:1 translation of the CPU code. Recursive trace,
// one thread per pixel, 8 x 8 blocks, and its two measured mistakes kept on purpose:
//   - double-precision leaks (Fp32DoubleLeaks: double literals and double math calls promote
//     part of the float work to double; flop_count_dp sees them);
//   - the framebuffer accumulated in global memory once per sample instead of once per pixel.
#include "renderers/cuda/carveout_override.h"
#include "renderers/cuda/paper_kernels.cuh"
#include "renderers/cuda/recursion_stack.h"
#include "renderers/registry.h"

namespace raylab {
namespace {

// The scene through a device pointer, as in cuda-fixed (whose comment says why).
__global__ void render_baseline(const SceneView* scene_ptr, PixelJob job) {
  const SceneView& scene = *scene_ptr;
  const uint32_t x = blockIdx.x * blockDim.x + threadIdx.x;
  const uint32_t y = blockIdx.y * blockDim.y + threadIdx.y;
  if (x >= job.width || y >= job.height) return;
  const size_t index = size_t(y) * job.width + x;
  DevicePixel* pixel = job.framebuffer + index;
  pixel->r = pixel->g = pixel->b = 0.0f;
  uint64_t rays = 0;
  for (uint32_t s = 0; s < job.spp; ++s) {
    const RngKey key{job.seed, y * job.width + x, s};
    Tracer<Fp32DoubleLeaks> tracer(scene, key, job.max_depth);
    const Vec3f c = tracer.trace(
        camera_ray<Fp32DoubleLeaks>(scene.camera, job.width, job.height, x, y, job.spp, key), 1, 1);
    rays += tracer.rays;
    // The paper's framebuffer mistake: a global read-modify-write per sample, with a double
    // division on the way.
    pixel->r += float(c.x / double(job.spp));
    pixel->g += float(c.y / double(job.spp));
    pixel->b += float(c.z / double(job.spp));
  }
  add_rays(job.ray_counter, rays);
}

class CudaBaseline final : public CudaRenderer {
 public:
  CudaBaseline() : CudaRenderer("cuda-baseline") {}

 private:
  void prepare_variant(const Scene& /*scene*/) override {
    set_recursion_stack(name_, settings_.max_depth, render_baseline);
    apply_carveout_override(render_baseline);
  }
  void launch() override {
    render_baseline<<<paper_grid(width_, height_), paper_block()>>>(scene_.device_view(),
                                                                    pixel_job());
    RAYLAB_CUDA_CHECK_LAUNCH("render_baseline");
  }
};

}  // namespace

void register_cuda_baseline(Registry& registry) {
  registry.add({"cuda-baseline",
                "the paper's CUDA baseline: recursive, fp64 leaks, framebuffer RMW per sample",
                Device::Cuda, "fp32+fp64 leaks", ~0u, kMaxRecursiveDepth,
                [] { return std::make_unique<CudaBaseline>(); }});
}

}  // namespace raylab
