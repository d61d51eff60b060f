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
};

}  // namespace raylab
