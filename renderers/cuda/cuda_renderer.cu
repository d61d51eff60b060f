#include <chrono>
#include <vector>

#include "profiling/nvtx.h"
#include "renderers/cuda/cuda_renderer.h"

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
    ray_counter_.allocate(1);
  }
  if (!start_) RAYLAB_CUDA_CHECK(cudaEventCreate(&start_));
  if (!stop_) RAYLAB_CUDA_CHECK(cudaEventCreate(&stop_));
  prepare_variant(scene);
  RAYLAB_CUDA_CHECK(cudaDeviceSynchronize());
}

RenderStats CudaRenderer::render(Image& image) {
  NvtxRange range(name_ + " render");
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
    std::vector<DevicePixel> pixels(framebuffer_.size());
    framebuffer_.download(pixels.data(), pixels.size());
    unsigned long long rays = 0;
    ray_counter_.download(&rays, 1);
    image.resize(width_, height_);
    for (size_t i = 0; i < pixels.size(); ++i)
      image.pixels[i] = {pixels[i].r, pixels[i].g, pixels[i].b};
    stats.rays = rays;
  }
  stats.kernel_ms = kernel_ms;
  stats.render_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - wall_start)
          .count();
  return stats;
}

}  // namespace raylab
