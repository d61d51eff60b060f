#include "profiling/nvtx.h"
#include "renderers/cuda/device_scene.h"

namespace raylab {

void DeviceScene::upload(const Scene& scene) {
  NvtxRange range("upload scene");
  spheres_.upload(scene.spheres);
  sphere_material_.upload(scene.sphere_material);
  vertices_.upload(scene.vertices);
  triangles_.upload(scene.triangles);
  triangle_material_.upload(scene.triangle_material);
  materials_.upload(scene.materials);
  lights_.upload(scene.lights);
  view_ = scene.view();  // counts, camera, ambient, features
  view_.spheres = spheres_.get();
  view_.sphere_material = sphere_material_.get();
  view_.vertices = vertices_.get();
  view_.triangles = triangles_.get();
  view_.triangle_material = triangle_material_.get();
  view_.materials = materials_.get();
  view_.lights = lights_.get();
  device_view_.upload(std::vector<SceneView>{view_});
}

size_t DeviceScene::bytes() const {
  return spheres_.bytes() + sphere_material_.bytes() + vertices_.bytes() + triangles_.bytes() +
         triangle_material_.bytes() + materials_.bytes() + lights_.bytes();
}

}  // namespace raylab
