#include "renderers/scene/scene.h"

#include <cmath>
#include <numbers>
#include <stdexcept>

namespace raylab {

uint32_t Scene::add_material(const Material& m) {
  materials.push_back(m);
  return uint32_t(materials.size() - 1);
}

void Scene::add_sphere(Vec3f centre, float radius, uint32_t material) {
  spheres.push_back({centre.x, centre.y, centre.z, radius});
  sphere_material.push_back(material);
}

uint32_t Scene::add_vertex(Vec3f v) {
  vertices.push_back(v);
  return uint32_t(vertices.size() - 1);
}

void Scene::add_triangle(uint32_t a, uint32_t b, uint32_t c, uint32_t material) {
  triangles.push_back({a, b, c});
  triangle_material.push_back(material);
}

uint32_t Scene::features() const {
  uint32_t f = 0;
  auto note_material = [&](uint32_t index) {
    if (index >= materials.size()) return;
    const Material& m = materials[index];
    if (m.reflectivity > 0) f |= kFeatureReflection;
    if (m.transparency > 0) f |= kFeatureRefraction;
    if ((m.reflectivity > 0 && m.glossiness > 0) ||
        (m.transparency > 0 && m.glossy_transparency > 0))
      f |= kFeatureGlossy;
  };
  if (!spheres.empty()) f |= kFeatureSpheres;
  if (!triangles.empty()) f |= kFeatureTriangles;
  // Only materials that some object uses count: an unused glass material costs nothing.
  std::vector<bool> used(materials.size(), false);
  for (uint32_t m : sphere_material)
    if (m < used.size()) used[m] = true;
  for (uint32_t m : triangle_material)
    if (m < used.size()) used[m] = true;
  for (uint32_t i = 0; i < used.size(); ++i)
    if (used[i]) note_material(i);
  for (const Light& l : lights) {
    switch (l.kind) {
      case LightKind::Point:
        f |= kFeaturePointLight;
        break;
      case LightKind::Directional:
        f |= kFeatureDirectionalLight;
        break;
      case LightKind::Spot:
        f |= kFeatureSpotLight;
        break;
      case LightKind::Area:
        f |= kFeatureAreaLight;
        break;
    }
  }
  return f;
}

SceneView Scene::view() const {
  SceneView v;
  v.spheres = spheres.data();
  v.sphere_material = sphere_material.data();
  v.sphere_count = uint32_t(spheres.size());
  v.vertices = vertices.data();
  v.triangles = triangles.data();
  v.triangle_material = triangle_material.data();
  v.vertex_count = uint32_t(vertices.size());
  v.triangle_count = uint32_t(triangles.size());
  v.materials = materials.data();
  v.material_count = uint32_t(materials.size());
  v.lights = lights.data();
  v.light_count = uint32_t(lights.size());
  v.ambient = ambient;
  v.background = background;
  v.camera = camera;
  v.camera.tan_half_fov = float(std::tan(double(camera.vfov_degrees) * std::numbers::pi / 360.0));
  v.features = features();
  return v;
}

std::string describe_features(uint32_t f) {
  static const std::pair<uint32_t, const char*> kNames[] = {
      {kFeatureSpheres, "spheres"},
      {kFeatureTriangles, "triangles"},
      {kFeatureReflection, "reflection"},
      {kFeatureRefraction, "refraction"},
      {kFeatureGlossy, "glossy"},
      {kFeaturePointLight, "point-light"},
      {kFeatureDirectionalLight, "directional-light"},
      {kFeatureSpotLight, "spot-light"},
      {kFeatureAreaLight, "area-light"}};
  std::string out;
  for (auto [bit, name] : kNames) {
    if (!(f & bit)) continue;
    if (!out.empty()) out += ", ";
    out += name;
  }
  return out.empty() ? "none" : out;
}

Camera camera_from_euler(Vec3f position, float pitch_degrees, float yaw_degrees, float vfov_degrees,
                         uint32_t width, uint32_t height) {
  const double pitch = pitch_degrees * std::numbers::pi / 180.0;
  const double yaw = yaw_degrees * std::numbers::pi / 180.0;
  // y' = y cos a - z sin a, z' = y sin a + z cos a, applied to (0,0,1) and (0,1,0).
  auto rotate = [&](Vec3d v) {
    Vec3d p{v.x, v.y * std::cos(pitch) - v.z * std::sin(pitch),
            v.y * std::sin(pitch) + v.z * std::cos(pitch)};
    return Vec3d{p.x * std::cos(yaw) + p.z * std::sin(yaw), p.y,
                 -p.x * std::sin(yaw) + p.z * std::cos(yaw)};
  };
  Camera c;
  c.position = position;
  // For (0,0,1) the rotation gives (0, -sin a, cos a): positive pitch looks down.
  Vec3d forward = rotate({0, 0, 1});
  Vec3d up = rotate({0, 1, 0});
  Vec3d right = cross(up, forward);  // left-handed, as the paper: x right, y up, z forward
  c.forward = Vec3f(normalize(forward));
  c.up = Vec3f(normalize(up));
  c.right = Vec3f(normalize(right));
  c.vfov_degrees = vfov_degrees;
  c.width = width;
  c.height = height;
  return c;
}

Camera camera_look_at(Vec3f position, Vec3f target, Vec3f up_hint, float vfov_degrees,
                      uint32_t width, uint32_t height) {
  Vec3d forward = Vec3d(target) - Vec3d(position);
  if (length(forward) == 0) throw std::invalid_argument("camera look_at equals its position");
  forward = normalize(forward);
  Vec3d right = cross(Vec3d(up_hint), forward);
  if (length(right) < 1e-9)
    throw std::invalid_argument("camera up is parallel to the view direction");
  right = normalize(right);
  Vec3d up = cross(forward, right);
  Camera c;
  c.position = position;
  c.forward = Vec3f(forward);
  c.up = Vec3f(up);
  c.right = Vec3f(right);
  c.vfov_degrees = vfov_degrees;
  c.width = width;
  c.height = height;
  return c;
}

}  // namespace raylab
