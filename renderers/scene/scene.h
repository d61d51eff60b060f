// The host scene: owns the flat arrays that SceneView points into. Built by the loaders
// (scene_json, obj_mesh, generator), checked by validate, read by every renderer.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "renderers/core/scene_view.h"

namespace raylab {

struct Scene {
  std::string name;

  std::vector<Vec4f> spheres;  // centre xyz, radius w
  std::vector<uint32_t> sphere_material;

  std::vector<Vec3f> vertices;
  std::vector<Vec3u> triangles;
  std::vector<uint32_t> triangle_material;

  std::vector<Material> materials;
  std::vector<Light> lights;

  Vec3f ambient{1, 1, 1};
  Vec3f background{0, 0, 0};
  Camera camera;

  // Appends and returns the index.
  uint32_t add_material(const Material& m);
  void add_sphere(Vec3f centre, float radius, uint32_t material);
  uint32_t add_vertex(Vec3f v);
  void add_triangle(uint32_t a, uint32_t b, uint32_t c, uint32_t material);

  // The features this scene uses, derived from its content (never stored, so never stale).
  uint32_t features() const;

  SceneView view() const;
};

// "spheres, triangles, reflection, ..." for messages and `raylab info`.
std::string describe_features(uint32_t features);

// Builds an orthonormal camera basis. Euler angles in degrees, applied as the paper does:
// rotate the view direction (0,0,1) about x by pitch (positive looks down), then about y by yaw.
Camera camera_from_euler(Vec3f position, float pitch_degrees, float yaw_degrees, float vfov_degrees,
                         uint32_t width, uint32_t height);
// Throws std::invalid_argument when target == position or up is parallel to the view.
Camera camera_look_at(Vec3f position, Vec3f target, Vec3f up, float vfov_degrees, uint32_t width,
                      uint32_t height);

}  // namespace raylab
