// A scene's arrays on the device, and the SceneView that points at them.
#pragma once

#include "renderers/core/scene_view.h"
#include "renderers/cuda/device_buffer.h"
#include "renderers/scene/scene.h"

namespace raylab {

class DeviceScene {
 public:
  void upload(const Scene& scene);
  const SceneView& view() const { return view_; }
  // The same view in device memory, for kernels that must not take its address as a kernel
  // parameter (cuda_fixed.cu says why).
  const SceneView* device_view() const { return device_view_.get(); }
  size_t bytes() const;

 private:
  DeviceBuffer<Vec4f> spheres_;
  DeviceBuffer<uint32_t> sphere_material_;
  DeviceBuffer<Vec3f> vertices_;
  DeviceBuffer<Vec3u> triangles_;
  DeviceBuffer<uint32_t> triangle_material_;
  DeviceBuffer<Material> materials_;
  DeviceBuffer<Light> lights_;
  SceneView view_;
  DeviceBuffer<SceneView> device_view_;
};

}  // namespace raylab
