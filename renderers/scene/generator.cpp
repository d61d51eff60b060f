#include "renderers/scene/generator.h"

#include <string>

#include "renderers/core/rng.h"

namespace raylab {
namespace {

// Tags the generator's Philox counters, so its stream never meets the renderers' (rng.h uses
// small Purpose values in the same word).
constexpr uint32_t kGeneratorStream = 0x5CE7E000u;

// lo + span * u for u = k / 2^24, k < 2^24: the numerator is an integer below 2^30, so the
// double is exact and the only rounding is the final one to float (no FMA can change it).
float uniform_between(uint32_t bits, int32_t lo, int32_t span) {
  const int64_t k = int64_t(bits >> 8);
  return float(double(int64_t(lo) * (int64_t(1) << 24) + int64_t(span) * k) * 0x1p-24);
}
// Uniform in [0, 1): k / 2^24.
float unit_closed_open(uint32_t bits) {
  return float(bits >> 8) * 0x1p-24f;
}
// Uniform in (0, 1): (2k + 1) / 2^24 for k < 2^23, exact in float and never 0 or 1, so no
// sphere has radius zero.
float unit_open(uint32_t bits) {
  return float(2 * (bits >> 9) + 1) * 0x1p-24f;
}

}  // namespace

Scene generate_paper_scene(uint32_t sphere_count, uint64_t seed) {
  Scene scene;
  scene.name = "paper random spheres: " + std::to_string(sphere_count) + " spheres, seed " +
               std::to_string(seed);
  scene.camera = camera_from_euler({0, 20, -20}, 30.0f, 0.0f, 30.0f, 1280, 720);
  scene.ambient = {1, 1, 1};
  scene.background = {0, 0, 0};
  // Two 4 x 4 rectangles in the x-y plane behind the spheres, 2 x 2 samples each.
  const struct { float x, intensity; } kAreaLights[] = {{0.0f, 1.4f}, {20.0f, 1.8f}};
  for (const auto& spec : kAreaLights) {
    Light light;
    light.kind = LightKind::Area;
    light.position = {spec.x, 20, 35};
    light.intensity = spec.intensity;
    light.u_axis = {4, 0, 0};
    light.v_axis = {0, 4, 0};
    light.samples = 2;
    scene.lights.push_back(light);
  }

  scene.materials.reserve(size_t(sphere_count) + 1);
  scene.spheres.reserve(size_t(sphere_count) + 1);
  scene.sphere_material.reserve(size_t(sphere_count) + 1);

  Material base;  // ka 0.2, kd 0.5, ks 0, shininess 128, specular white (scene_types.h)
  base.ka = 0.2f;
  base.kd = 0.5f;
  base.ks = 0.0f;
  base.shininess = 128.0f;
  Material ground = base;
  ground.diffuse = Vec3f(51.0f / 255.0f);
  scene.add_sphere({0, -10004, 20}, 10000, scene.add_material(ground));

  const uint32_t key_lo = uint32_t(seed), key_hi = uint32_t(seed >> 32);
  for (uint32_t i = 0; i < sphere_count; ++i) {
    const Random4 shape = philox4x32_10(i, 0, kGeneratorStream, 0, key_lo, key_hi);
    const Random4 colour = philox4x32_10(i, 1, kGeneratorStream, 0, key_lo, key_hi);
    Material m = base;
    m.diffuse = {unit_closed_open(colour.v[0]), unit_closed_open(colour.v[1]),
                 unit_closed_open(colour.v[2])};
    m.reflectivity = i % 5 == 0 ? 1.0f : 0.0f;
    scene.materials.push_back(m);
    scene.spheres.push_back({uniform_between(shape.v[0], -11, 22),
                             uniform_between(shape.v[1], -3, 10),
                             uniform_between(shape.v[2], 5, 15), unit_open(shape.v[3])});
    scene.sphere_material.push_back(i + 1);
  }
  return scene;
}

}  // namespace raylab
