#include <chrono>
#include <cstring>
#include <type_traits>
#include <vector>

#include "profiling/nvtx.h"
#include "renderers/cuda/cuda_renderer.h"
#include "renderers/cuda/paper_kernels.cuh"
#include "renderers/cuda/restack_probe.h"

namespace raylab {

void require_cuda_device(const std::string& variant) {
  int count = 0;
  cudaError_t err = cudaGetDeviceCount(&count);
  if (err != cudaSuccess || count == 0) {
    cudaGetLastError();
    int driver = 0;
    cudaDriverGetVersion(&driver);
    const std::string why = driver == 0          ? "no NVIDIA driver is loaded (no GPU here)"
                            : err != cudaSuccess ? std::string(cudaGetErrorString(err))
                                                 : "the driver reports no CUDA device";
    throw UnsupportedScene(variant + " needs a CUDA device: " + why);
  }
}

CudaRenderer::~CudaRenderer() {
  if (start_) cudaEventDestroy(start_);
  if (stop_) cudaEventDestroy(stop_);
}

void CudaRenderer::prepare(const Scene& scene, const RenderSettings& settings) {
  NvtxRange range(name_ + " prepare");
  require_cuda_device(name_);
  settings_ = settings;
  width_ = settings.width ? settings.width : scene.camera.width;
  height_ = settings.height ? settings.height : scene.camera.height;
  scene_.upload(scene);
  {
    NvtxRange alloc("allocate framebuffer");
    framebuffer_.allocate(size_t(width_) * height_);
    framebuffer_host_.allocate(size_t(width_) * height_);
    ray_counter_.allocate(1);
  }
  if (!start_) RAYLAB_CUDA_CHECK(cudaEventCreate(&start_));
  if (!stop_) RAYLAB_CUDA_CHECK(cudaEventCreate(&stop_));
  prepare_variant(scene);
  RAYLAB_CUDA_CHECK(cudaDeviceSynchronize());
}

RenderStats CudaRenderer::render(Image& image) {
  NvtxRange range(name_ + " render");
  apply_restack_probe();  // outside the frame's wall time
  const auto wall_start = std::chrono::steady_clock::now();
  RAYLAB_CUDA_CHECK(cudaMemset(ray_counter_.get(), 0, sizeof(unsigned long long)));
  RAYLAB_CUDA_CHECK(cudaEventRecord(start_));
  launch();
  RAYLAB_CUDA_CHECK(cudaEventRecord(stop_));
  RAYLAB_CUDA_CHECK(cudaEventSynchronize(stop_));
  RAYLAB_CUDA_CHECK(cudaGetLastError());
  float kernel_ms = 0;
  RAYLAB_CUDA_CHECK(cudaEventElapsedTime(&kernel_ms, start_, stop_));

  RenderStats stats;
  {
    NvtxRange download("download");
    // Into page-locked memory, then one copy into the image: a pageable destination took
    // about 6 ms for a 1280 x 720 frame on the H200 (wall minus kernel time, 2026-12-13).
    framebuffer_.download(framebuffer_host_.get(), framebuffer_.size());
    unsigned long long rays = 0;
    ray_counter_.download(&rays, 1);
    static_assert(sizeof(DevicePixel) == sizeof(Vec3f) && std::is_trivially_copyable_v<Vec3f>);
    image.width = width_;
    image.height = height_;
    image.pixels.resize(framebuffer_.size());  // every pixel is overwritten just below
    std::memcpy(static_cast<void*>(image.pixels.data()), framebuffer_host_.get(),
                framebuffer_.size() * sizeof(Vec3f));
    stats.rays = rays;
  }
  stats.kernel_ms = kernel_ms;
  stats.render_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - wall_start)
          .count();
  return stats;
}

PixelJob CudaRenderer::pixel_job() const {
  return PixelJob{width_,
                  height_,
                  settings_.spp,
                  settings_.max_depth,
                  settings_.seed,
                  framebuffer_.get(),
                  ray_counter_.get()};
}

}  // namespace raylab
