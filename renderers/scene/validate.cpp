#include "renderers/scene/validate.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace raylab {
namespace {

bool finite(float v) {
  return std::isfinite(v);
}
bool finite(Vec3f v) {
  return finite(v.x) && finite(v.y) && finite(v.z);
}
// Colours are linear [0, 1] (scenes/README.md); brightness goes in intensities.
bool unit_color(Vec3f c) {
  return c.x >= 0 && c.x <= 1 && c.y >= 0 && c.y <= 1 && c.z >= 0 && c.z <= 1;
}

std::string at(const char* array, size_t index) {
  return std::string(array) + "[" + std::to_string(index) + "]";
}

}  // namespace

bool triangle_is_degenerate(Vec3f a, Vec3f b, Vec3f c) {
  // In double, from the float vertices the renderers see. A sine of the smallest angle below
  // ~1e-10 cannot give a float normal; exactly coincident or collinear vertices give zero.
  Vec3d ab = Vec3d(b) - Vec3d(a), ac = Vec3d(c) - Vec3d(a), bc = Vec3d(c) - Vec3d(b);
  double longest = std::max({dot(ab, ab), dot(ac, ac), dot(bc, bc)});
  double twice_area = length(cross(ab, ac));
  if (!(longest > 0) || !std::isfinite(twice_area)) return true;
  if (twice_area <= 1e-10 * longest) return true;
  // The float normal is what a renderer normalises: it must not vanish or overflow.
  Vec3f n = cross(b - a, c - a);
  float n2 = dot(n, n);
  return !(n2 > 0) || !std::isfinite(n2);
}

std::vector<std::string> validate_scene(const Scene& s) {
  std::vector<std::string> errors;
  auto error = [&](const std::string& place, const std::string& message) {
    errors.push_back(place + ": " + message);
  };
  if (s.sphere_material.size() != s.spheres.size())
    error("sphere_material", "has " + std::to_string(s.sphere_material.size()) + " entries for " +
                                 std::to_string(s.spheres.size()) + " spheres");
  if (s.triangle_material.size() != s.triangles.size())
    error("triangle_material", "has " + std::to_string(s.triangle_material.size()) +
                                   " entries for " + std::to_string(s.triangles.size()) +
                                   " triangles");
  if (s.spheres.empty() && s.triangles.empty())
    error("scene", "has no objects (no spheres and no triangles)");

  for (size_t i = 0; i < s.materials.size(); ++i) {
    const Material& m = s.materials[i];
    const float scalars[] = {m.ka,           m.kd,  m.ks,         m.shininess,
                             m.reflectivity, m.ior, m.glossiness, m.glossy_transparency,
                             m.transparency};
    bool ok = finite(m.diffuse) && finite(m.specular);
    for (float v : scalars) ok = ok && finite(v) && v >= 0;
    if (!ok) error(at("materials", i), "has a negative, NaN or infinite parameter");
    if (!(m.ior > 0)) error(at("materials", i), "ior must be > 0");
    if (!(m.reflectivity <= 1 && m.transparency <= 1))
      error(at("materials", i), "reflectivity and transparency must be in [0, 1]");
    if (!unit_color(m.diffuse) || !unit_color(m.specular))
      error(at("materials", i), "colours must be in [0, 1]");
  }
  for (size_t i = 0; i < s.spheres.size(); ++i) {
    const Vec4f& sp = s.spheres[i];
    if (!finite(Vec3f{sp.x, sp.y, sp.z}) || !finite(sp.w))
      error(at("spheres", i), "has a NaN or infinite coordinate");
    else if (!(sp.w > 0))
      error(at("spheres", i), "radius " + std::to_string(sp.w) + " must be > 0");
    if (i < s.sphere_material.size() && s.sphere_material[i] >= s.materials.size())
      error(at("spheres", i), "material " + std::to_string(s.sphere_material[i]) +
                                  " is out of range (" + std::to_string(s.materials.size()) +
                                  " materials)");
  }
  for (size_t i = 0; i < s.vertices.size(); ++i)
    if (!finite(s.vertices[i])) error(at("vertices", i), "has a NaN or infinite coordinate");
  for (size_t i = 0; i < s.triangles.size(); ++i) {
    const Vec3u& t = s.triangles[i];
    if (t.x >= s.vertices.size() || t.y >= s.vertices.size() || t.z >= s.vertices.size()) {
      error(at("triangles", i),
            "vertex index out of range (" + std::to_string(s.vertices.size()) + " vertices)");
      continue;
    }
    if (triangle_is_degenerate(s.vertices[t.x], s.vertices[t.y], s.vertices[t.z]))
      error(at("triangles", i), "has zero area");
    if (i < s.triangle_material.size() && s.triangle_material[i] >= s.materials.size())
      error(at("triangles", i), "material " + std::to_string(s.triangle_material[i]) +
                                    " is out of range (" + std::to_string(s.materials.size()) +
                                    " materials)");
  }
  for (size_t i = 0; i < s.lights.size(); ++i) {
    const Light& l = s.lights[i];
    bool ok = finite(l.position) && finite(l.direction) && finite(l.color) && finite(l.intensity) &&
              finite(l.u_axis) && finite(l.v_axis) && finite(l.cos_inner) && finite(l.cos_outer);
    if (!ok) error(at("lights", i), "has a NaN or infinite parameter");
    if (uint32_t(l.kind) > uint32_t(LightKind::Area))
      error(at("lights", i), "unknown light kind " + std::to_string(uint32_t(l.kind)));
    if (!(l.intensity >= 0)) error(at("lights", i), "intensity must be >= 0");
    if (!unit_color(l.color)) error(at("lights", i), "colour must be in [0, 1]");
    if (l.kind == LightKind::Area) {
      if (l.samples < 1 || l.samples > kMaxAreaLightSamples)
        error(at("lights", i),
              "samples must be in [1, " + std::to_string(kMaxAreaLightSamples) + "]");
      if (!(length(cross(Vec3d(l.u_axis), Vec3d(l.v_axis))) > 0))
        error(at("lights", i), "area light rectangle has zero area");
    }
    if ((l.kind == LightKind::Directional || l.kind == LightKind::Spot) &&
        !(std::fabs(length(Vec3d(l.direction)) - 1.0) < 1e-5))
      error(at("lights", i), "direction is not a unit vector");
  }
  const Camera& c = s.camera;
  if (!finite(c.position) || !finite(c.forward) || !finite(c.up) || !finite(c.right))
    error("camera", "has a NaN or infinite component");
  if (!(c.vfov_degrees > 0 && c.vfov_degrees < 180))
    error("camera", "fov must be in (0, 180) degrees");
  if (c.width < 1 || c.height < 1 || c.width > kMaxImageSide || c.height > kMaxImageSide)
    error("camera", "resolution " + std::to_string(c.width) + " x " + std::to_string(c.height) +
                        " is outside [1, " + std::to_string(kMaxImageSide) + "]");
  for (const Vec3f* axis : {&c.forward, &c.up, &c.right})
    if (!(std::fabs(length(Vec3d(*axis)) - 1.0) < 1e-5)) {
      error("camera", "basis is not orthonormal");
      break;
    }
  if (!finite(s.ambient) || !(s.ambient.x >= 0 && s.ambient.y >= 0 && s.ambient.z >= 0))
    error("ambient", "must be finite and >= 0");
  if (!unit_color(s.background)) error("background", "must be a colour in [0, 1]");
  return errors;
}

}  // namespace raylab
