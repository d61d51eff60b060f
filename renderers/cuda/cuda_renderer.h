// What every CUDA variant shares: scene upload, framebuffer, ray counter, CUDA-event timing of
// the render kernels, download. A variant supplies only launch().
#pragma once

#include <string>

#include "renderers/cuda/device_scene.h"
#include "renderers/renderer.h"

namespace raylab {

struct PixelJob;  // paper_kernels.cuh

// One output pixel as the kernels write it.
struct DevicePixel {
  float r, g, b;
};

class CudaRenderer : public Renderer {
 public:
  explicit CudaRenderer(std::string name) : name_(std::move(name)) {}
  ~CudaRenderer() override;

  void prepare(const Scene& scene, const RenderSettings& settings) override;
  RenderStats render(Image& image) override;

 protected:
  // Launch the render kernel(s) on the default stream; checked by the caller.
  virtual void launch() = 0;
  // Called at the end of prepare(), once the scene is on the device.
  virtual void prepare_variant(const Scene& /*scene*/) {}
  // What every render kernel is told of the frame: its size, the settings and the buffers.
  PixelJob pixel_job() const;

  const std::string name_;
  DeviceScene scene_;
  RenderSettings settings_;
  uint32_t width_ = 0, height_ = 0;
  DeviceBuffer<DevicePixel> framebuffer_;
  PinnedBuffer<DevicePixel> framebuffer_host_;  // where render() downloads the frame
  DeviceBuffer<unsigned long long> ray_counter_;

 private:
  cudaEvent_t start_ = nullptr, stop_ = nullptr;
};

// Fails with the reason when no device is usable, before any allocation.
void require_cuda_device(const std::string& variant);

}  // namespace raylab
